"""Bring your own vehicle: an aerodynamic table from CSV and an engine model of your own.

Run: python examples/custom_vehicle.py   (about 20 s). See docs/vehicle.md.
"""

import math
import tempfile
from pathlib import Path

import numpy as np

import ascentguide as ag
from ascentguide.assemble import flight_options
from ascentguide.model.constants import G0_MPS2
from ascentguide.model.vehicle import KeshmiriAero, PointMassVehicle, TableAero
from ascentguide.offline import solve_energy_domain


class MyScramjet:
    """An engine is one method: (Mach, alpha rad, throttle, density, speed) -> (thrust N, Isp s).

    Written with + - * / and ** only, so CasADi can differentiate it and generate C from it.
    This one is the paper's scramjet with a 5 % better specific impulse.
    """

    name = "my-scramjet"

    def thrust_isp(self, mach, alpha_rad, throttle, density_kgpm3, speed_mps):
        alpha_deg = alpha_rad * 180 / math.pi
        c_t = 1.4 - 0.1 * mach + 0.008 * alpha_deg - 0.0012 * mach * alpha_deg**2
        isp_s = 1.05 * (-81.0 * mach**2 + 1004.0 * mach - 52.0) + 100.0 * throttle
        return 0.5 * throttle * isp_s * density_kgpm3 * speed_mps * G0_MPS2 * c_t, isp_s


def write_aero_table(path):
    """A Mach x alpha table (columns mach, alpha_deg, cl, cd): here a fit with 3 % less drag."""
    mach, alpha = np.meshgrid(np.linspace(2.0, 16.0, 29), np.linspace(-2.0, 14.0, 17), indexing="ij")
    cl, cd = KeshmiriAero().coefficients(mach, np.radians(alpha))
    rows = np.column_stack([mach.ravel(), alpha.ravel(), np.ravel(cl), 0.97 * np.ravel(cd)])
    np.savetxt(path, rows, delimiter=",", header="mach,alpha_deg,cl,cd", comments="")


with tempfile.TemporaryDirectory() as tmp:
    csv = Path(tmp) / "my_aero.csv"
    write_aero_table(csv)
    vehicle = PointMassVehicle(aerodynamics=TableAero.from_csv(csv), propulsion=MyScramjet(), name="mine")

scenario = ag.load_scenario()  # the mission, constraints and cases; only the vehicle is ours
nominal = ag.problem(scenario, vehicle=vehicle)
coarse = solve_energy_domain(nominal, intervals=40)  # cold starts on fine meshes are fragile:
reference = solve_energy_domain(nominal, intervals=120, guess=coarse.trajectory)  # refine from 40
print(f"off-line optimum: {reference.fuel_kg:.1f} kg in {reference.final_time_s:.1f} s ({reference.status})")

truth = ag.problem(scenario, "case4", vehicle=vehicle)  # cl -10 %, cd +10 %, 1 km high
law, _ = ag.make_law("correction", scenario, nominal, reference.trajectory)
flight = ag.fly(truth, nominal, law, reference.trajectory.control_at_energy, flight_options(scenario))
errors = flight.terminal_errors(truth)
reached = flight.reached_final_energy
print(f"case4 with the correction law: fuel {flight.fuel_kg:.1f} kg, reached E_f: {reached}")
print("terminal errors: " + ", ".join(f"{k} {v:+.3f}" for k, v in errors.items()))
