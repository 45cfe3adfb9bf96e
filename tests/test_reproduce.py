"""The full Table 2 reproduction on the default scenario (issue 4's acceptance), about 75 s."""

import json

import numpy as np
import pytest

from ascentguide import assemble
from ascentguide.experiments.table2 import reproduce
from ascentguide.scenario import load_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    # in this process: on two cores beside another test worker a local Dask cluster only adds
    # its processes' start-up (the Dask path is test_a_dask_cluster_gives_the_serial_run_to_the_digit)
    out = tmp_path_factory.mktemp("results")
    return reproduce(load_scenario(), out, show_progress=False, workers=1), out


def _rows(result, law):
    return [r for r in result[0]["rows"] if r["guidance"] == law]


def test_correction_guidance_meets_the_papers_table2(result):
    rows = _rows(result, "correction")
    assert len(rows) == 5
    for r in rows:  # the paper's worst figures; measured (anchored, end game) <= 2.5 m, 0.012 m/s, 0.110 deg
        assert r["reached_final_energy"]
        assert abs(r["dr_f_m"]) <= 110.0
        assert abs(r["dv_f_mps"]) <= 0.5
        assert abs(r["dgamma_f_deg"]) <= 0.25
        assert r["q_max_pa"] <= 140_700.0  # measured <= 140.04 kPa
        # The goal of issue 4: under 0.3 %. Measured +0.249 to +0.289 % (the README's table): the
        # margin, 0.011 % (0.6 kg), is above the 0.38 kg another CPU moved the default law's fuel
        # (this law's did not move at all, README "Measured on").
        assert r["gap_percent"] < 0.3


def test_the_papers_law_meets_its_table2_and_is_shown_honestly(result):
    # The paper's law as published (no anchor, softplus throttle, exact Hessian) flown
    # beside the others; measured on an AMD EPYC: <= 7.44 m, 0.036 m/s, 0.153 deg, gap +0.436 to
    # +0.545 % (on an Intel Xeon <= 7.68 m, 0.112 deg, +0.43 to +0.48 %: its last bits grow), and
    # more fuel than tracking in cases 1 to 3 (the table shows it).
    rows = {r["case"]: r for r in _rows(result, "paper")}
    tracking = {r["case"]: r for r in _rows(result, "tracking")}
    assert len(rows) == 5
    for r in rows.values():
        assert r["outcome"] == "pass"
        assert abs(r["dr_f_m"]) <= 110.0 and abs(r["dv_f_mps"]) <= 0.5 and abs(r["dgamma_f_deg"]) <= 0.25
        assert 0.3 < r["gap_percent"] < 0.6
    assert sum(rows[c]["fuel_kg"] > tracking[c]["fuel_kg"] for c in rows) >= 1


def test_the_default_law_reaches_ten_times_the_papers_accuracy(result):
    assert assemble.DEFAULT == "correction-adaptive" and len(_rows(result, assemble.DEFAULT)) == 5
    for r in _rows(result, assemble.DEFAULT):  # measured <= 0.06 m, 3e-4 m/s, 0.000 deg
        assert abs(r["dr_f_m"]) <= 10.0
        assert abs(r["dv_f_mps"]) <= 0.05
        assert abs(r["dgamma_f_deg"]) <= 0.02
        assert r["q_max_pa"] <= 140_700.0
        assert r["gap_percent"] < 0.3  # measured +0.147 to +0.165 % (AMD EPYC)


def test_tracking_reaches_the_target_within_the_same_tolerances(result):
    tracking = {r["case"]: r for r in _rows(result, "tracking")}
    adaptive = {r["case"]: r for r in _rows(result, "correction-adaptive")}
    for case, r in tracking.items():  # measured <= 20.4 m, 0.099 m/s, 0.155 deg, 140.64 kPa
        assert r["reached_final_energy"]
        assert abs(r["dr_f_m"]) <= 110.0
        assert abs(r["dv_f_mps"]) <= 0.5
        assert abs(r["dgamma_f_deg"]) <= 0.25
        assert r["q_max_pa"] <= 140_700.0
        assert r["fuel_kg"] > adaptive[case]["fuel_kg"]  # measured 8.0 to 27.2 kg more


def test_correction_saves_fuel_over_tracking_growing_with_the_altitude_error(result):
    # The paper's claim for its own law (nominal model). Measured savings of the anchored
    # default: 1.99, 4.96, 6.91, 11.53, 20.33 kg (on the 40-interval reference: 3.07 to
    # 21.45). Case 1 (no initial error) is asserted with a margin so that a change that
    # loses the anchoring's gain shows: the paper's problem (anchored = false) loses it.
    corr = {r["case"]: r["fuel_kg"] for r in _rows(result, "correction")}
    track = {r["case"]: r["fuel_kg"] for r in _rows(result, "tracking")}
    saving = {c: track[c] - corr[c] for c in corr}
    assert all(saving[c] > 0 for c in corr)
    assert saving["case1"] > 1.0
    assert saving["case4"] > saving["case2"] and saving["case5"] > saving["case3"]  # +-1000 m vs +-500 m


def test_equal_terms_optimum_is_a_lower_bound_and_correction_beats_tracking_on_it(result):
    # The hindsight optimum with each flight's own landing as the target and its q_max as
    # the limit: the flight is feasible for it, so it burns at least that (to the 40-interval
    # discretisation, 1e-4). On those terms the paper's law beats tracking in all five
    # cases (measured: +0.24 to +0.29 % against +0.33 to +0.68 %), case 1 included.
    for r in result[0]["rows"]:
        assert r["fuel_kg"] >= r["equal_terms_fuel_kg"] * (1 - 1e-4)
    corr = {r["case"]: r["equal_terms_gap_percent"] for r in _rows(result, "correction")}
    track = {r["case"]: r["equal_terms_gap_percent"] for r in _rows(result, "tracking")}
    assert all(corr[c] < track[c] for c in corr)


def test_every_flight_burns_at_least_the_hindsight_optimum(result):
    # The hindsight optimum is a lower bound for any law that meets the constraints.
    for r in result[0]["rows"]:
        assert r["fuel_kg"] >= r["hindsight_fuel_kg"] * (1 - 1e-4)


def test_files_and_json_schema(result):
    import xarray as xr

    _, out = result

    def strict(name):  # JSON has no NaN or Infinity: other tools reject them
        raise ValueError(f"non-standard JSON constant {name}")

    table = json.loads((out / "table2.json").read_text(), parse_constant=strict)
    keys = {"case", "guidance", "dr_f_m", "dv_f_mps", "dgamma_f_deg", "fuel_kg", "q_max_pa"}
    keys |= {"hindsight_fuel_kg", "cycles", "cycle_ms_median", "law", "outcome"}
    assert len(table["rows"]) == 20 and all(keys <= set(r) for r in table["rows"])
    assert table["default_law"] == assemble.DEFAULT and table["passed"] is True
    assert (out / "table2.csv").read_text().count("\n") == 21
    for n in range(4, 9):
        assert len(list(out.glob(f"figure{n}_*.png"))) == 1
    with xr.open_dataset(out / "histories.nc", engine="scipy") as ds:
        assert dict(ds.sizes)["case"] == 5 and dict(ds.sizes)["law"] == 4
        alt = ds["altitude_m"].sel(case="case4", law="correction").values
        assert abs(np.nanmax(alt) - 35_000.0) < 110.0
        assert ds["q_pa"].attrs["units"] == "Pa" and ds["q_pa"].attrs["long_name"] == "dynamic pressure"
        assert "time_s" in ds.coords and ds.attrs["Conventions"] == "CF-1.8"
        assert ds["outcome"].attrs["flag_meanings"].split()[0] == "pass"
        assert int(ds["outcome"].sel(case="case1", law="paper")) == 0  # pass
        accepted = ds["cycle_accepted"]  # stored as int8 flags, -1 (read back as NaN) where absent
        assert (
            accepted.encoding["dtype"] == np.int8 and accepted.attrs["flag_meanings"] == "rejected accepted"
        )
        assert set(np.unique(accepted.values[np.isfinite(accepted.values)])) <= {0.0, 1.0}
        # units from each field's name; the outcome reads back as the int8 of its flags
        assert ds["cycle_altitude_error_m"].attrs["units"] == "m"
        assert ds["cycle_flight_path_error_deg"].attrs["units"] == "degree"
        assert ds["outcome"].dtype == np.int8 and ds["outcome"].attrs["flag_values"].dtype == np.int8
        assert list(ds["cycle"].values[:3]) == [0, 1, 2] and "sample" in ds.coords
        status = ds["cycle_status_code"]  # every cycle's CycleStatus, as flags
        assert status.attrs["flag_meanings"].split()[:3] == ["ok", "step_rejected", "line_search_failed"]


def test_a_second_run_resumes_from_the_cache(result, monkeypatch):
    # In this process (workers=1), with flying forbidden: every flight comes from the cache.
    from ascentguide.experiments import table2

    def no_flight(*args, **kwargs):
        raise AssertionError("a cached flight was flown again")

    monkeypatch.setattr(table2, "fly_case", no_flight)
    first, out = result
    again = reproduce(load_scenario(), out, show_progress=False, workers=1)
    assert again["rows"] == first["rows"]


def test_equal_terms_is_nan_for_a_flight_that_missed_the_final_energy():
    # No optimum is solved for a flight that never reached E_f: its landing is not a target.
    from ascentguide.experiments.hindsight import equal_terms

    out = equal_terms(load_scenario(), "case1", {"reached_final_energy": False}, ())
    assert np.isnan(out["equal_terms_fuel_kg"]) and np.isnan(out["equal_terms_gap_percent"])


def test_the_flight_itself_seeds_its_equal_terms_optimum(result):
    # The flown trajectory is feasible for its own equal-terms problem: from it alone IPOPT
    # converges, to a lower bound of the flight (measured for case 1's correction flight:
    # 5450.71 kg, 0.07 kg below the optimum from the two optimal seeds), and the table keeps
    # the lowest over all its seeds (these two and every flight of the case).
    from ascentguide import assemble
    from ascentguide.experiments.cache import load_run
    from ascentguide.experiments.hindsight import equal_terms, flown_seed

    first, out = result
    (path,) = (out / "runs").glob("*/case1-correction.json")
    row, record = load_run(path)
    scenario = load_scenario()
    alone = equal_terms(scenario, "case1", row, (flown_seed(assemble.problem(scenario, "case1"), record),))
    assert np.isfinite(alone["equal_terms_fuel_kg"])
    assert row["fuel_kg"] >= alone["equal_terms_fuel_kg"] * (1 - 1e-4)
    assert row["equal_terms_fuel_kg"] <= alone["equal_terms_fuel_kg"] + 1e-9


def test_a_dask_cluster_gives_the_serial_run_to_the_digit(tmp_path):
    # Cases run on a local Dask cluster (the default on more than one core) must give
    # exactly what one process gives: same code, same inputs, one case per worker.
    scenario = load_scenario()
    scenario = scenario.model_copy(update={"cases": [scenario.case("case1"), scenario.case("case4")]})
    laws = ("tracking",)
    serial = reproduce(scenario, tmp_path / "serial", laws=laws, show_progress=False, workers=1)
    on_dask = reproduce(scenario, tmp_path / "dask", laws=laws, show_progress=False, workers=2)
    assert [r["case"] for r in on_dask["rows"]] == ["case1", "case4"]
    keys = ("fuel_kg", "dr_f_m", "dgamma_f_deg", "hindsight_fuel_kg", "equal_terms_fuel_kg")
    for a, b in zip(serial["rows"], on_dask["rows"]):
        assert all(a[k] == b[k] for k in keys)


def test_without_a_local_cluster_the_cases_run_in_process(monkeypatch, caplog):
    # Where no local Dask cluster can start (no sockets, say), the runner says so and returns
    # False, and reproduce runs the cases itself rather than failing.
    import dask.distributed

    from ascentguide.experiments.runner import run_on_dask

    def refuse(**_):
        raise OSError("no sockets here")

    monkeypatch.setattr(dask.distributed, "LocalCluster", refuse)
    with caplog.at_level("WARNING", logger="ascentguide"):
        assert run_on_dask([(str, ("case1",))], lambda i, r: None, 2) is False
    assert any("no sockets here" in m for m in caplog.messages)  # a warning of the package's logger


def test_own_scenario_both_laws_land_and_correction_burns_less():
    # examples/other_cases.toml (cl +10 %, cd -10 %; speed -30 m/s; gamma +1 deg; density,
    # thrust and drag), the tracking law with its 1 deg alpha margin, each case flown as
    # reproduce flies it (fly_case on each law's reference; reproduce's own path is the
    # fixture's). Measured: tracking <= 32.8 m, 0.159 m/s, 0.186 deg; correction <= 18.6 m,
    # 0.090 m/s, 0.098 deg; the correction burns 8.29, 15.86, 8.75 and 18.77 kg less.
    from pathlib import Path

    from ascentguide.experiments.flight import fly_case

    scenario = load_scenario(Path(__file__).parents[1] / "examples" / "other_cases.toml")
    reference = assemble.solve_reference(scenario)
    flown = assemble.law_references(scenario, ("correction", "tracking"), reference)
    for case in [c.name for c in scenario.cases]:
        fuel = {}
        for law in ("correction", "tracking"):
            r = fly_case(scenario, case, law, flown[law]).row
            assert r["reached_final_energy"]
            assert abs(r["dr_f_m"]) <= 110.0
            assert abs(r["dv_f_mps"]) <= 0.5
            assert abs(r["dgamma_f_deg"]) <= 0.25
            fuel[law] = r["fuel_kg"]
        assert fuel["correction"] < fuel["tracking"]
    tracking_fuel = assemble.solve_tracking_reference(scenario, reference).trajectory.fuel_kg
    assert tracking_fuel > reference.trajectory.fuel_kg + 10.0  # measured +16.2 kg


def test_a_failed_nominal_seeded_hindsight_leaves_the_other_seeds(tmp_path, monkeypatch):
    # A user's case may be too far for IPOPT to reach from the nominal optimum. The case
    # must still be flown and its hindsight found from the flight and the reference
    # (here the nominal-seeded solves are made to fail; tracking, case 1).
    from ascentguide import assemble

    real = assemble.solve_offline

    def no_nominal_seed(scenario, case=None, nominal=None, fallback=True, search=False):
        if case is not None and nominal is not None and nominal.status != "flown":
            raise assemble.SolveError("refused")
        return real(scenario, case, nominal, fallback, search)

    monkeypatch.setattr(assemble, "solve_offline", no_nominal_seed)
    scenario = load_scenario()
    scenario = scenario.model_copy(update={"cases": [scenario.case("case1")]})
    out = reproduce(scenario, tmp_path, laws=("tracking",), show_progress=False, workers=1)
    row, hindsight = out["rows"][0], out["hindsight"]["case1"]
    assert hindsight["seed"] in ("tracking", "reference")
    assert np.isnan(hindsight["nominal_seed_fuel_kg"])
    # With every seed: 5450.55 kg (tracking +0.294 %). Measured here: 5451.09 kg from the
    # reference seed, tracking +0.284 %; IPOPT's local optima differ by about 1 kg.
    assert abs(hindsight["fuel_kg"] / 5450.55 - 1) < 2e-4
    assert 0 < row["gap_percent"] < 1
