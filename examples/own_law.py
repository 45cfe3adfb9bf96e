"""A guidance law of your own, by name: one class and one ``register_law`` call.

Run: python examples/own_law.py   (about 20 s). See docs/guidance.md.

The law here is a deliberately simple one: the off-line optimum's controls,
with alpha corrected in proportion to the altitude and flight-path errors
against the optimum at the current energy. It is not a good law (it ends
about 140 m and 0.3 deg off on case 1, outside the paper's tolerances,
where tracking lands): the point is how little it takes to fly one. Once
registered, a scenario can name it (``[guidance] law = "proportional"``)
and ``fly_case``, ``reproduce --laws`` and ``montecarlo --laws`` fly it
like the built-in laws.
"""

import ascentguide as ag
from ascentguide.guidance.base import GuidanceResult, Status, command_schedule, within_bounds
from ascentguide.model.dynamics import energy_of_si, si_from_normalised
from ascentguide.scenario import default_scenario_text


class ProportionalLaw:
    """alpha = alpha_opt(E) + k_h (h_opt(E) - h) + k_gamma (gamma_opt(E) - gamma)."""

    def __init__(self, model, reference, k_h_rad_per_m=1e-5, k_gamma=1.0):
        self.model, self.reference, self.k = model, reference, (k_h_rad_per_m, k_gamma)

    def step(self, navigation_state_si, time_s=None):
        h, _, gamma, _ = navigation_state_si
        e = energy_of_si(navigation_state_si[0], navigation_state_si[1])
        h_opt, _, gamma_opt, _ = si_from_normalised(self.model.vehicle, self.reference.state_at(e))
        control = self.reference.control.copy()
        control[:, 0] += self.k[0] * (h_opt - h) + self.k[1] * (gamma_opt - gamma)
        control = within_bounds(control, self.model.u_lower, self.model.u_upper)
        return GuidanceResult(command=command_schedule(self.reference, control), status=Status())


ag.register_law(
    "proportional",
    ag.LawSpec(
        "the optimum's controls, alpha corrected in proportion to the altitude and flight-path errors",
        build=lambda scenario, model, reference, navigation_std=None: (
            ProportionalLaw(model, reference),
            None,
        ),
        short="prop",
    ),
)

if __name__ == "__main__":
    scenario = ag.load_scenario()
    reference = ag.solve_reference(scenario).trajectory
    for law in ("proportional", "tracking"):
        flown = ag.fly_case(scenario, "case1", law, reference)
        errors = ", ".join(f"{k} {v:+.2f}" for k, v in flown.terminal_errors.items())
        print(f"{law}: {flown.outcome}, reached E_f {flown.row['reached_final_energy']}, {errors}")
    text = default_scenario_text().replace('law = "correction-adaptive"', 'law = "proportional"')
    print("a scenario can name it:", ag.parse_scenario(text, "<example>").guidance.law)
