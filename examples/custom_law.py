"""A guidance law of your own: one class and one ``register_law`` call (docs/own_law.md).

Run: python examples/custom_law.py   (about a minute). It flies case 1 and a 20-run campaign.
The law: the off-line optimum's controls, alpha corrected in proportion to the altitude and
flight-path errors against the optimum at the current energy. It is not a good law; the point is
how little it takes to fly one (measured: case 1 ends 139 m and 0.28 deg off, where tracking lands).
"""

import tempfile

import ascentguide as ag
from ascentguide.model.dynamics import energy_of_si, si_from_normalised


class ProportionalLaw(ag.FixedModel):
    """alpha = alpha_opt(E) + k_h (h_opt(E) - h) + k_gamma (gamma_opt(E) - gamma)."""

    def __init__(self, model, reference, k_h_rad_per_m=1e-5, k_gamma=1.0):
        self.model, self.reference, self.k = model, reference, (k_h_rad_per_m, k_gamma)

    def step(self, navigation_state_si, time_s=None):
        h, v, gamma, _ = navigation_state_si
        h_opt, _, gamma_opt, _ = si_from_normalised(
            self.model.vehicle, self.reference.state_at(energy_of_si(h, v))
        )
        control = self.reference.control.copy()
        control[:, 0] += self.k[0] * (h_opt - h) + self.k[1] * (gamma_opt - gamma)
        control = ag.within_bounds(control, self.model.u_lower, self.model.u_upper)
        return ag.GuidanceResult(command=ag.command_schedule(self.reference, control), status=ag.Status())


def build(scenario, model, reference, navigation_std=None):
    return ProportionalLaw(model, reference), None  # (the law, no estimator)


ag.register_law("proportional", ag.LawSpec("alpha corrected on the optimum's errors", build, short="prop"))

if __name__ == "__main__":
    scenario = ag.load_scenario()
    flown = ag.fly_case(scenario, "case1", "proportional")
    errors = ", ".join(f"{k} {v:+.2f}" for k, v in flown.terminal_errors.items())
    print(f"case 1: {flown.outcome}, reached E_f {flown.row['reached_final_energy']}, {errors}")
    with tempfile.TemporaryDirectory() as out:
        summary = ag.run_campaign(
            scenario, out, runs=20, seed=2026, laws=["proportional"], show_progress=False
        )
    print("20 runs:", summary["laws"]["proportional"]["outcomes"])
