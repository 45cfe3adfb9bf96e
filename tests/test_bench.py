"""A smoke run of the cost benchmark at a tiny size (the full one is `ascentguide bench`)."""

import pytest

from ascentguide.experiments.bench import format_report, run
from ascentguide.scenario import load_scenario


@pytest.mark.slow
def test_benchmark_runs_and_reports_every_figure():
    r = run(load_scenario(), quick=True, with_c=False, progress=lambda m: None)
    for key in (
        "correction_ms_median",
        "correction_ms_p99",
        "ipopt_ms_median",
        "ratio_ipopt_over_correction",
        "rti_ms_median",
        "ratio_rti_over_correction",
    ):
        assert r[key] > 0
    assert r["correction_backend"] == "casadi"  # with_c=False: no compiled cycle
    assert r["correction_casadi_ms_median"] > 0
    assert r["machine"]["cores"] >= 1
    assert [row["nodes"] for row in r["n_scaling"]["rows"]] == [5, 10]
    assert "(c) NLP guidance" in format_report(r)
    # whole flights (quick: case 1 only), each law's time split into parts that add up to it
    assert r["flight_s_median"] > 0 and r["flights_per_core_second"] > 0
    assert r["ratio_flight_over_tracking_flight"] > 0
    assert set(r["flight_time_shares"]) == {"plant", "guidance", "prediction", "recording", "other"}
    assert sum(r["flight_time_shares"].values()) == pytest.approx(1.0, abs=1e-9)
    assert [row["outcome"] for row in r["throughput"]["correction-adaptive"]["rows"]] == ["pass"]
    assert r["throughput"]["correction-adaptive"]["warm_up_s"] > 0  # the untimed first flight
