"""An engine named in the scenario: the paper's scramjet as fits or tables, and bad engine input."""

import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.model.vehicle import PAPER_C_T_TERMS, PAPER_ISP_TERMS, PaperScramjet, Scramjet
from ascentguide.scenario import ScenarioError, default_scenario_text, parse_scenario

ENGINE = "[vehicle.engine]                 # the scramjet"


def _samples(n=200, seed=0):
    """Mach, alpha (rad), throttle, density, speed over the flight's envelope."""
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(3.0, 8.0, n),
        np.radians(rng.uniform(0.0, 12.0, n)),
        rng.uniform(0.05, 1.0, n),
        rng.uniform(0.005, 0.1, n),
        rng.uniform(900.0, 2400.0, n),
    )


def _engine_scenario(lines, source="engine.toml"):
    text = default_scenario_text().replace('model = "paper-scramjet"', lines, 1)
    return parse_scenario(text, source)


def test_the_papers_fits_as_data_equal_the_paper_scramjet():
    # eqs. (55) to (57) written as terms of a polynomial against the paper's closed form: the
    # same numbers to rounding (relative 1e-12; measured 3.2e-14).
    fits, paper = Scramjet.from_fits(PAPER_C_T_TERMS, PAPER_ISP_TERMS), PaperScramjet()
    for args in zip(*_samples()):
        (t_f, i_f), (t_p, i_p) = fits.thrust_isp(*args), paper.thrust_isp(*args)
        assert abs(t_f - t_p) <= 1e-12 * abs(t_p) and abs(i_f - i_p) <= 1e-12 * abs(i_p)


def test_engine_tables_reproduce_the_fit_they_tabulate(tmp_path):
    # C_T is of degree 1 in Mach and 2 in alpha, Isp of degree 2 in Mach and 1 in the throttle;
    # tabulated on Mach 2..16 (0.5), alpha -2..14 deg (1) and throttle 0..1 (0.1), the cubic
    # B-splines reproduce them within 1e-9 relative between the grid points (measured 6.5e-11).
    mach, alpha = np.meshgrid(np.arange(2.0, 16.01, 0.5), np.arange(-2.0, 14.01, 1.0), indexing="ij")
    c_t = 1.4 - 0.1 * mach + 0.008 * alpha - 0.0012 * mach * alpha**2
    rows = np.column_stack([mach.ravel(), alpha.ravel(), c_t.ravel()])
    np.savetxt(tmp_path / "c_t.csv", rows, delimiter=",", header="mach,alpha_deg,c_t", comments="")
    mach, phi = np.meshgrid(np.arange(2.0, 16.01, 0.5), np.linspace(0.0, 1.0, 11), indexing="ij")
    isp = -81.0 * mach**2 + 1004.0 * mach - 52.0 + 100.0 * phi
    rows = np.column_stack([mach.ravel(), phi.ravel(), isp.ravel()])
    np.savetxt(tmp_path / "isp.csv", rows, delimiter=",", header="mach,throttle,isp_s", comments="")
    scenario = _engine_scenario(
        'model = "tables"\nc_t_table_csv = "c_t.csv"\nisp_table_csv = "isp.csv"', str(tmp_path / "s.toml")
    )
    table, paper = assemble.build_engine(scenario), PaperScramjet()
    for args in zip(*_samples()):
        (t_t, i_t), (t_p, i_p) = (float(v) for v in table.thrust_isp(*args)), paper.thrust_isp(*args)
        assert abs(t_t - t_p) <= 1e-9 * abs(t_p) and abs(i_t - i_p) <= 1e-9 * abs(i_p)


def test_a_better_isp_from_the_scenario_burns_less_fuel():
    # The paper's mission with an Isp 5 % better at every Mach and throttle (each Isp term x 1.05),
    # given in the scenario alone. At the same thrust the mass flow T / (Isp g0) would fall by
    # 1/1.05, so the fuel would be the paper's / 1.05 (4964.5 kg on 40 intervals); the thrust is
    # the Isp's too (T = 0.5 phi Isp rho v g0 C_T), so the climb is faster and the optimum burns
    # less than that (measured 4906.44 kg against the paper's 5212.71 kg). The paper's terms given
    # as fits give the default engine's optimum to 1e-9 relative (measured: equal).
    better = [[1.05 * c, i, j] for c, i, j in PAPER_ISP_TERMS]
    same = _engine_scenario(
        f'model = "fits"\nc_t_terms = {[list(t) for t in PAPER_C_T_TERMS]}\n'
        f"isp_terms = {[list(t) for t in PAPER_ISP_TERMS]}"
    )
    mine = _engine_scenario(
        f'model = "fits"\nc_t_terms = {[list(t) for t in PAPER_C_T_TERMS]}\nisp_terms = {better}'
    )
    paper = assemble.solve_offline(parse_scenario(default_scenario_text(), "<default>")).fuel_kg
    assert abs(assemble.solve_offline(same).fuel_kg - paper) <= 1e-9 * paper
    assert 0.9 * paper < assemble.solve_offline(mine).fuel_kg < paper / 1.05


@pytest.mark.parametrize(
    "lines, expected",
    [
        ('model = "fits"\nc_t_terms = [[1.4, 0, 0]]', "model = 'fits' needs isp_terms"),
        ('model = "tables"', "needs c_t_table_csv and isp_table_csv"),
        ('model = "fits"\nc_t_terms = [[1.4, 7, 0]]\nisp_terms = [[1000.0, 0, 0]]', "powers must be 0 to 6"),
        ('model = "rocket"', "vehicle.engine.model"),
    ],
)
def test_bad_engine_settings_are_named(lines, expected):
    with pytest.raises(ScenarioError, match="vehicle.engine") as err:
        _engine_scenario(lines)
    assert expected in str(err.value) and "\n" not in str(err.value)


def test_a_missing_engine_table_is_named(tmp_path):
    scenario = _engine_scenario(
        'model = "tables"\nc_t_table_csv = "none.csv"\nisp_table_csv = "isp.csv"', str(tmp_path / "s.toml")
    )
    with pytest.raises(ScenarioError, match="vehicle.engine: .*none.csv"):
        assemble.build_vehicle(scenario)
