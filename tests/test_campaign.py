"""Monte Carlo campaigns: exact draws, records that survive a kill, a real Dask scheduler, replay."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ascentguide import assemble
from ascentguide.closedloop import STATUSES
from ascentguide.experiments.campaign import (
    RECORD_KEYS,
    platform_differences,
    record_differences,
    replay,
    run_campaign,
)
from ascentguide.experiments.sampling import draw, unit_draws
from ascentguide.scenario import load_scenario, parse_scenario

pytestmark = pytest.mark.slow
LAWS = (assemble.DEFAULT, "tracking")
RUNS = 3


def comparable(table):
    """A campaign's table without its wall times, sorted: what must agree between two runs of it."""
    return table.drop(columns=["wall_s"]).sort_values(["run", "law"]).reset_index(drop=True)


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    summary = run_campaign(load_scenario(), out, RUNS, seed=5, laws=LAWS, workers=1, show_progress=False)
    return out, summary, pd.read_parquet(out / "runs.parquet")


def test_run_k_draws_the_same_whatever_the_campaign():
    envelope = load_scenario().dispersions
    for sampler in ("random", "sobol"):
        ten, three = draw(envelope, 10, 7, sampler), draw(envelope, 3, 7, sampler)
        assert ten[:3] == three  # a prefix: the same runs, bit for bit
    assert draw(envelope, 8, 7, "lhs") == draw(envelope, 8, 7, "lhs")
    # every draw inside its uniform support; LHS puts one point in each of the 8 strata
    u = unit_draws(8, 7, 7, "lhs")
    assert sorted(np.floor(u[:, 0] * 8).astype(int)) == list(range(8))
    for run in draw(envelope, 50, 3, "random"):
        assert -0.12 <= run["cl_bias"] <= 0.12 and -1200 <= run["d_altitude_m"] <= 1200


def test_a_clipped_normal_stays_inside_its_clip():
    text = "[dispersions]\nd_mass_kg = {distribution = 'normal', mean = 0.0, std = 500.0, clip_sigma = 2}\n"
    scenario = parse_scenario(
        "[initial]\naltitude_m = 20000.0\nvelocity_mps = 1000.0\n"
        "[target]\naltitude_m = 35000.0\nvelocity_mps = 2000.0\n" + text
    )
    values = np.array([r["d_mass_kg"] for r in draw(scenario.dispersions, 2000, 1, "random")])
    assert np.all(np.abs(values) <= 1000.0) and abs(np.mean(values)) < 30.0
    # a truncated normal at 2 sigma has std 0.880 sigma (scipy.stats.truncnorm(-2, 2).std())
    assert np.std(values) == pytest.approx(0.880 * 500.0, rel=0.05)


def test_records_and_summary(local):
    out, summary, table = local
    params = list(load_scenario().dispersions.parameters())
    statuses = [f"cycles_{s}" for s in STATUSES]
    assert list(table.columns) == ["run", "law", *params, *RECORD_KEYS[2:], *statuses]
    assert (table[statuses].sum(axis=1) == table["cycles"]).all()  # every cycle has one status
    assert len(table) == RUNS * len(LAWS) and set(table["law"]) == set(LAWS)
    assert set(table["outcome"]) <= {"pass", "lost", "terminal_miss", "q_exceeded", "bad_command", "error"}
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["runs"] == RUNS and on_disk["seed"] == 5 and on_disk["default_law"] == assemble.DEFAULT
    for law in LAWS:
        entry = on_disk["laws"][law]
        assert entry["flown"] == RUNS and sum(entry["outcomes"].values()) == RUNS
        assert 0.0 <= entry["success_lower_bound"] < 1.0
    assert on_disk["zero_failure_runs"] == {"0.99": 230, "0.999": 2302}
    for name in ("terminal_errors", "q_max", "fuel_ecdf", "failure_map"):
        assert (out / f"{name}.png").stat().st_size > 10_000


def test_every_law_flies_the_same_draws(local):
    _, _, table = local
    params = list(load_scenario().dispersions.parameters())
    by_law = [table[table["law"] == law][params].to_numpy() for law in LAWS]
    assert np.array_equal(by_law[0], by_law[1])


def test_replay_gives_the_record(local, tmp_path):
    out, _, table = local
    for run, law in ((0, "tracking"), (2, assemble.DEFAULT)):
        record, _ = replay(out, run, law)
        row = table[(table["run"] == run) & (table["law"] == law)].iloc[0]
        for key in RECORD_KEYS:
            if key != "wall_s":
                assert record[key] == row[key] or (record[key] != record[key] and row[key] != row[key]), key
        assert (out / "replay" / f"run{run:05d}-{law}.png").stat().st_size > 10_000
        assert record_differences(out, record) == {}  # every field, the q history too, to the bit
    import xarray as xr

    with xr.open_dataset(out / "replay" / "run00000-tracking.nc", engine="scipy") as ds:
        assert ds.sizes["law"] == 1 and "altitude_m" in ds


def test_a_killed_campaign_resumes_without_losing_or_repeating(local, tmp_path):
    # The CLI in one process, SIGKILLed once two records exist; run again with the same
    # arguments it flies only what is missing and gives the uninterrupted campaign's table.
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "ascentguide.cli", "montecarlo", "--runs", str(RUNS), "--seed", "5"]
    args += ["--laws", ",".join(LAWS), "--workers", "1", "--out", str(out), "--quiet"]
    first = subprocess.Popen(args)
    deadline = time.time() + 300
    while len(list((out / "records").glob("*.json"))) < 2 and time.time() < deadline:
        time.sleep(0.2)
    first.send_signal(signal.SIGKILL)
    first.wait()
    done_before = len(list((out / "records").glob("*.json")))
    assert 2 <= done_before < RUNS * len(LAWS)
    for path in (out / "records").glob("*.json"):  # every visible record is whole
        assert json.loads(path.read_text())["law"] in LAWS
    again = subprocess.run(args, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    resumed = pd.read_parquet(out / "runs.parquet")
    assert len(resumed) == RUNS * len(LAWS) and not resumed.duplicated(["run", "law"]).any()
    pd.testing.assert_frame_equal(comparable(resumed), comparable(local[2]))


def test_other_arguments_in_the_same_directory_are_refused(local):
    out, _, _ = local
    from ascentguide.experiments.campaign import CampaignError

    with pytest.raises(CampaignError, match="seed"):
        run_campaign(load_scenario(), out, RUNS, seed=6, laws=LAWS, workers=1, show_progress=False)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def scheduler():
    """A running ``dask scheduler`` with two one-thread ``dask worker`` processes (no nanny, so
    killing one loses it): ``(address, workers)``, torn down after the test."""
    dask = str(Path(sys.executable).parent / "dask")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    processes = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet
        )
    ]
    worker = [dask, "worker", address, "--nthreads", "1", "--no-dashboard", "--no-nanny"]
    workers = [subprocess.Popen(worker, **quiet) for _ in range(2)]
    processes += workers
    try:
        from dask.distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address, workers
    finally:
        for p in reversed(processes):  # the workers first, then their scheduler
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=30)


def test_a_real_scheduler_and_two_workers_give_the_local_records(local, scheduler, tmp_path):
    out = tmp_path / "distributed"
    run_campaign(load_scenario(), out, RUNS, seed=5, laws=LAWS, scheduler=scheduler[0], show_progress=False)
    pd.testing.assert_frame_equal(comparable(pd.read_parquet(out / "runs.parquet")), comparable(local[2]))


def test_a_lost_worker_recomputes_nothing_already_handed_over(scheduler, tmp_path):
    """Issue 30: losing a worker made the scheduler fly again records already on disk. Each job
    logs its index and process when it finishes; the worker that finished the third job is
    killed as that result is handed over. Every job handed over before the kill ran exactly
    once (a result still held by the client would be recomputed when its worker is lost)."""
    from ascentguide.experiments.runner import run_on_dask

    address, workers = scheduler
    log = tmp_path / "log"

    def job(k):
        time.sleep(0.4)
        with open(log, "a") as f:
            f.write(f"{k} {os.getpid()}\n")
        return k, os.getpid()

    handed, before_kill = [], []

    def done(_, result):
        k, pid = result
        handed.append(k)
        if len(handed) == 3:
            before_kill.extend(handed)
            os.kill(pid, signal.SIGKILL)

    run_on_dask([(job, (k,)) for k in range(12)], done, scheduler=address)
    assert sorted(handed) == list(range(12))
    assert [w.poll() for w in workers].count(-signal.SIGKILL) == 1  # one worker was lost
    runs = [int(line.split()[0]) for line in log.read_text().splitlines()]
    assert [runs.count(k) for k in before_kill] == [1, 1, 1]


def test_hindsight_adds_the_gap(tmp_path):
    out = tmp_path / "hindsight"
    summary = run_campaign(
        load_scenario(), out, 1, seed=5, laws=("tracking",), hindsight=True, workers=1, show_progress=False
    )
    table = pd.read_parquet(out / "runs.parquet")
    assert {"hindsight_fuel_kg", "hindsight_feasible", "gap"} <= set(table.columns)
    row = table.iloc[0]
    assert bool(row["hindsight_feasible"]) and row["hindsight_fuel_kg"] > 4000
    if row["outcome"] in ("pass", "terminal_miss", "q_exceeded"):
        assert row["gap"] == pytest.approx(100 * (row["fuel_kg"] / row["hindsight_fuel_kg"] - 1))
    assert "gap_percent" in summary["laws"]["tracking"]


def test_a_campaign_of_another_version_is_refused_in_one_line(local, tmp_path):
    # campaign.json from a version whose scenario has a field this one does not know: `replay`
    # says so in one line (exit 2), not with pydantic's traceback.
    out, _, _ = local
    identity = json.loads((out / "campaign.json").read_text())
    identity["scenario"]["guidance"]["future_option"] = 1
    identity["version"] = "9.9.9"
    other = tmp_path / "other"
    other.mkdir()
    (other / "campaign.json").write_text(json.dumps(identity))
    done = subprocess.run(
        [sys.executable, "-m", "ascentguide.cli", "montecarlo", "replay", str(other), "0"],
        capture_output=True,
        text=True,
    )
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert "written by 9.9.9" in lines[0] and "guidance.future_option" in lines[0]


def test_a_replay_that_does_not_reproduce_its_record_says_so_and_exits_5(local, tmp_path):
    # The campaign's record of run 0 (tracking) altered in its fuel by 1e-9 kg: the replay flies
    # the draw again, names the field on stderr (even with --quiet) and exits 5.
    out, _, _ = local
    other = tmp_path / "other"
    shutil.copytree(out, other)
    path = other / "records" / "run00000-tracking.json"
    record = json.loads(path.read_text())
    record["fuel_kg"] += 1e-9
    path.write_text(json.dumps(record))
    args = [sys.executable, "-m", "ascentguide.cli", "montecarlo", "--quiet", "replay", str(other), "0"]
    done = subprocess.run([*args, "--law", "tracking"], capture_output=True, text=True)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 5 and len(lines) == 1 and done.stdout == "", done.stderr
    assert "differs from the campaign's record in 1 field: fuel_kg" in lines[0]


def test_the_platform_is_recorded_and_a_replay_elsewhere_is_told(local, tmp_path):
    # The same draw flown on an Intel Xeon with AVX-512 and on an AMD EPYC without it gave
    # case 1 fuel 5457.75 and 5457.52 kg (docs/montecarlo.md): a replay must say where it differs.
    out, _, _ = local
    identity = json.loads((out / "campaign.json").read_text())
    assert platform_differences(out) == {}
    assert set(identity["platform"]) >= {"numpy", "casadi", "cpu", "avx512f"}
    other = tmp_path / "other"
    shutil.copytree(out, other)
    elsewhere = {**identity["platform"], "cpu": "Another CPU", "numpy": "1.0"}
    (other / "campaign.json").write_text(json.dumps({**identity, "platform": elsewhere}))
    here = identity["platform"]
    assert platform_differences(other) == {
        "cpu": ("Another CPU", here["cpu"]),
        "numpy": ("1.0", here["numpy"]),
    }
    # resuming it here (nothing left to fly) keeps where it was started and lists this platform once
    for _ in range(2):
        run_campaign(load_scenario(), other, RUNS, seed=5, laws=LAWS, workers=1, show_progress=False)
    resumed = json.loads((other / "campaign.json").read_text())
    assert resumed["platform"] == elsewhere and resumed["resumed_on"] == [here]


def test_a_damaged_record_is_named_moved_aside_and_its_run_flown_again(local, tmp_path, caplog):
    # Records are written atomically; one damaged outside (truncated) is named in one line and
    # its run flown again, to the record it had (the same draw and noise stream).
    out, _, table = local
    other = tmp_path / "other"
    shutil.copytree(out, other)
    damaged = other / "records" / "run00001-tracking.json"
    damaged.write_text('{"run": 1, "law": "trac')
    with caplog.at_level("WARNING"):
        run_campaign(load_scenario(), other, RUNS, seed=5, laws=LAWS, workers=1, show_progress=False)
    assert any(str(damaged) in m and "flown again" in m for m in caplog.messages)
    aside = damaged.with_name(damaged.name + ".corrupt")  # moved aside, kept as it was found
    assert aside.read_text() == '{"run": 1, "law": "trac' and damaged.exists()
    again = pd.read_parquet(other / "runs.parquet")
    assert comparable(again).equals(comparable(table))


def test_the_campaign_writes_a_report_a_person_reads(local):
    # report.html: one self-contained page (no file beside it is linked) with the summary per
    # law, the requirements, the worst runs each with its replay command, the failure drivers
    # (or the sentence that nothing failed) and the campaign's figures embedded as PNG.
    import base64
    from html.parser import HTMLParser

    out, summary, table = local

    class Page(HTMLParser):
        def __init__(self):
            super().__init__()
            self.tables, self.images, self.cells, self.links = {}, [], [], []
            self._table = None

        def handle_starttag(self, tag, attrs):
            attrs = dict(attrs)
            if tag == "table":
                self._table = attrs["id"]
                self.tables[self._table] = []
            elif tag == "tr" and self._table:
                self.tables[self._table].append([])
            elif tag == "img":
                self.images.append(attrs["src"])
            elif tag in ("a", "link", "script"):
                self.links.append(attrs)

        def handle_endtag(self, tag):
            if tag == "table":
                self._table = None

        def handle_data(self, data):
            if self._table and self.tables[self._table] and data.strip():
                self.tables[self._table][-1].append(data.strip())

    page = Page()
    page.feed((out / "report.html").read_text())
    assert set(page.tables) >= {"summary", "requirements", "worst"} and not page.links
    header, *rows = page.tables["summary"]
    assert [r[0] for r in rows] == list(LAWS)
    for law, row in zip(LAWS, rows):
        e = summary["laws"][law]
        assert row[1:3] == [str(e["flown"]), str(e["outcomes"]["pass"])]
        assert row[9] == f"{e['success_lower_bound']:.4f}"
    assert len(page.tables["requirements"]) == 5
    worst = page.tables["worst"][1:]
    assert len(worst) == len(table)  # 3 runs a law, fewer than the page's five
    replays = [r[-1] for r in worst]
    assert all(r.startswith(f"ascentguide montecarlo replay {out} ") for r in replays)
    figures = [name for name, _ in __import__("ascentguide.reporting.report").reporting.report.FIGURES]
    present = [name for name in figures if (out / name).exists()]
    assert len(page.images) == len(present) >= 3
    for src in page.images:
        assert base64.b64decode(src.removeprefix("data:image/png;base64,"))[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_record_keeps_the_flights_q_history_and_the_campaign_its_envelope(local):
    # q at 51 fractions of each flight's own energy span to E_f (linear interpolation): on a
    # record where q is 100 kPa times the energy flown the history is exactly 100 f; a flight that
    # ended short has NaN past its end. The campaign draws the envelope (median, 1 %-99 % band).
    from ascentguide.experiments.campaign import Q_HISTORY_FRACTIONS, q_history_kpa

    energy = np.linspace(-1.0, -0.5, 7)
    q = q_history_kpa({"energy": energy, "q_pa": 1e5 * (energy + 1.0) / 0.5}, -0.5)
    assert np.allclose(q, 100 * Q_HISTORY_FRACTIONS, atol=1e-9)
    short = q_history_kpa({"energy": energy[:4], "q_pa": np.zeros(4)}, -0.5)  # ended at 50 %
    assert np.all(np.isnan(short[Q_HISTORY_FRACTIONS > 0.5 + 1e-9])) and not np.isnan(short[25])
    out, _, table = local
    records = [json.loads(p.read_text()) for p in sorted((out / "records").glob("*.json"))]
    assert all(len(r["q_history_kpa"]) == 51 for r in records)
    assert (out / "q_envelope.png").stat().st_size > 10_000


def test_a_run_out_of_reach_after_its_thrust_loss_is_excused_and_judged_against_the_best():
    # A constructed table of six runs (summarise alone, nothing flown): one passes, one misses
    # with its target still reachable after the loss (judged), four out of reach (excused), two
    # of them within twice the best landing found, one of those two against a best IPOPT did not
    # converge on, and one with no landing found that flies (NaN: not within). The bound is
    # Clopper-Pearson on 1 of 2 judged.
    import pandas as pd
    from scipy.stats import beta

    from ascentguide.experiments.campaign import summarise

    rows = [
        ("pass", pd.NA, float("nan"), float("nan"), pd.NA),
        ("terminal_miss", True, 0.0, 4.0, True),
        ("terminal_miss", False, 8.0, 9.0, True),
        ("terminal_miss", False, 5.0, 12.0, True),
        ("terminal_miss", False, 6.0, 11.0, False),
        ("terminal_miss", False, float("nan"), 7.0, False),  # no landing found flies
    ]
    table = pd.DataFrame(
        {
            "run": range(len(rows)),
            "law": "correction-adaptive",
            "outcome": [r[0] for r in rows],
            "fault_reachable": pd.array([r[1] for r in rows], dtype="boolean"),
            "fault_best_weighted_miss": [r[2] for r in rows],
            "law_weighted_miss": [r[3] for r in rows],
            "fault_best_converged": pd.array([r[4] for r in rows], dtype="boolean"),
            **{k: 1.0 for k in ("dr_f_m", "dv_f_mps", "dgamma_f_deg", "q_max_pa", "fuel_kg")},
        }
    )
    entry = summarise(table, ("correction-adaptive",), 6, 1, "random", [])["laws"]["correction-adaptive"]
    assert entry["excused"] == 4 and entry["passed"] == 1
    assert entry["out_of_reach"] == {
        "runs": 4,
        "best_flown": 3,
        "within_twice_best": 2,
        "best_converged": 2,
        "within_twice_converged_best": 1,
    }
    # one-sided 90 %: the lower bound of 1 success in 2 trials is the 10 % quantile of Beta(1, 2)
    assert entry["success_lower_bound"] == pytest.approx(beta.ppf(0.1, 1, 2), rel=1e-12)


def test_a_converged_landing_within_the_requirements_excuses_no_miss():
    # A run is excused only where no landing that passes was found (hindsight.landing_passes).
    # The reference flies to the target exactly (errors ~1e-9 m), so as a converged least-miss
    # landing it passes, though its weighted miss is not the 0 of a converged target NLP; the
    # same landing unconverged proves nothing; 200 m high at E_f (requirements: 110 m) fails.
    import dataclasses

    from ascentguide.experiments.hindsight import landing_passes
    from ascentguide.model.constants import EARTH_RADIUS_M
    from ascentguide.offline.landing import Landing

    scenario = load_scenario()
    reference = assemble.solve_reference(scenario).trajectory
    assert landing_passes(scenario, Landing(0.5, 0.01, 0.5, True, "Solve_Succeeded", reference))
    assert not landing_passes(
        scenario, Landing(0.5, 0.01, 0.5, False, "Maximum_Iterations_Exceeded", reference)
    )
    high = reference.state.copy()
    high[-1, 0] += 200.0 / EARTH_RADIUS_M
    off = dataclasses.replace(reference, state=high)
    assert not landing_passes(scenario, Landing(200.0, 0.0, 2.0, True, "Solve_Succeeded", off))
