"""The command line as a user meets it: exit status, and one-line messages for bad input before any work."""

import os
import stat
import subprocess
import sys

import pytest

from ascentguide.scenario import default_scenario_text

#: run the command line, then print on stderr's last line the heavy modules it imported and,
#: with PROBE_SOLVERS set, how many IPOPT solvers it built
_PROBE = """
import os, sys
built = []
if os.environ.get("PROBE_SOLVERS"):
    import casadi
    nlpsol = casadi.nlpsol
    casadi.nlpsol = lambda *a, **k: built.append(1) or nlpsol(*a, **k)
import ascentguide.cli as cli
status = cli.main()
heavy = ("casadi", "scipy", "dask", "xarray", "matplotlib")
print("probe:", len(built), *[m for m in heavy if m in sys.modules], file=sys.stderr)
sys.exit(status)
"""


def run(*args, cwd=None, count_solvers=False):
    """Run ``ascentguide ARGS``; returns (exit status, stdout, stderr, probe).

    ``probe``: None where argparse exits first, else ``(solvers built, heavy
    modules imported)``; ``count_solvers`` imports CasADi first to count them.
    """
    env = {**os.environ, "PROBE_SOLVERS": "1"} if count_solvers else None
    command = [sys.executable, "-c", _PROBE, *args]
    done = subprocess.run(command, capture_output=True, text=True, cwd=cwd, env=env)
    lines = done.stderr.splitlines()
    probe = None
    if lines and lines[-1].startswith("probe:"):
        words, lines = lines[-1].split()[1:], lines[:-1]
        probe = int(words[0]), set(words[1:])
    return done.returncode, done.stdout, "\n".join(lines), probe


def one_line_error(err):
    lines = err.strip().splitlines()
    return len(lines) == 1 and "Traceback" not in err and lines[0]


def scenario_file(tmp_path, old=None, new=None, name="s.toml"):
    text = default_scenario_text()
    if old is not None:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / name
    path.write_text(text)
    return path


def test_version():
    from ascentguide import __version__

    status, out, _, _ = run("--version")
    assert status == 0 and out.strip() == f"ascentguide {__version__}"


def test_help_version_and_bad_arguments_print_before_any_heavy_import():
    code = (
        "import sys, contextlib, io, ascentguide.cli as cli\n"
        "argvs = (['--help'], ['--version'], ['montecarlo', '--runs', '0'], ['montecarlo', '--seed', '-1'],\n"
        "         ['reproduce', '--laws', 'bogus'])\n"
        "for argv in argvs:\n"
        "    with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()), "
        "contextlib.redirect_stderr(io.StringIO()):\n"
        "        cli.main(argv)\n"
        "print(*[m for m in ('casadi', 'scipy', 'dask', 'xarray', 'matplotlib') if m in sys.modules])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "", (done.stdout, done.stderr)


def test_seeds_are_non_negative_and_laws_named_once():
    status, _, err, _ = run("montecarlo", "--seed", "-1")
    assert status == 2 and "argument --seed: must be an integer >= 0, got '-1'" in err
    status, _, err, _ = run("montecarlo", "--laws", "tracking,tracking")
    assert status == 2 and "argument --laws: each law once" in err


def test_unwritable_output_paths_fail_at_once(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    cases = [
        (["reproduce", "--out", str(blocker)], "--out"),
        (["reproduce", "--out", str(blocker / "sub")], "--out"),
        (["optimize", "--json", str(blocker / "x.json")], "--json"),
        (
            ["optimize", "--plot", str(tmp_path / "figure.xyz")],
            "the file type must be one of .png, .pdf, .svg",
        ),
        (["bench", "--json", str(tmp_path)], "is a directory"),
        (["codegen", "--out", str(blocker)], "exists and is not a directory"),
    ]
    if os.path.isdir("/proc"):  # no one, root included, makes a directory there
        cases.append((["reproduce", "--out", "/proc/ascentguide-results"], "--out /proc/ascentguide-results"))
    for args, expected in cases:
        status, _, err, probe = run(*args)
        line = one_line_error(err)
        assert status == 2 and line and expected in line, (args, err)
        assert probe == (0, set()), probe  # refused before the scenario, let alone a solve, loads


def test_a_benchmarks_output_file_is_checked_when_its_argument_is_parsed(tmp_path, capsys):
    # reporting.files.output_file, the benchmarks' --json type: a path under a file is refused by
    # argparse (its usage, then one line naming the argument; exit 2), before any flight; a good
    # one is made ready (its parent too).
    import argparse

    from ascentguide.reporting.files import output_file

    parser = argparse.ArgumentParser(prog="bench")
    parser.add_argument("--json", type=output_file)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as exit_:
        parser.parse_args(["--json", str(blocker / "x.json")])
    err = capsys.readouterr().err
    line = err.strip().splitlines()[-1]
    assert exit_.value.code == 2 and "Traceback" not in err
    assert "argument --json" in line and "exists and is not a directory" in line
    good = parser.parse_args(["--json", str(tmp_path / "new" / "x.json")]).json
    assert good.parent.is_dir() and not good.exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_a_read_only_directory_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    status, _, err, _ = run("reproduce", "--out", str(ro / "results"))
    assert status == 2 and "cannot write" in one_line_error(err)


@pytest.mark.parametrize(
    "content, expected",
    [
        (b"\x00\x01\x02binary\xff\xfe", "not a text file"),
        ("altitude = 'h\u00f6he'\n".encode("latin-1"), "not a text file"),
    ],
)
def test_binary_or_non_utf8_scenario(tmp_path, content, expected):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    status, _, err, _ = run("optimize", "--scenario", str(path))
    assert status == 2 and expected in one_line_error(err)


@pytest.mark.parametrize(
    "csv_text, expected",
    [
        ("", "needs the columns mach, alpha_deg, cl, cd; missing mach, alpha_deg, cl, cd"),
        ("mach,alpha_deg,cl,cd\n", "the table has no rows"),
        ("a,b\n1,2\n", "missing mach, alpha_deg, cl, cd"),
        ("mach,alpha_deg,cl,cd\n4,0,0.1\n", "every row needs four numbers"),
    ],
)
def test_bad_aero_tables(tmp_path, csv_text, expected):
    (tmp_path / "aero.csv").write_text(csv_text)
    path = scenario_file(
        tmp_path, 'aerodynamics = "keshmiri2005"', 'aerodynamics = "table"\naero_table_csv = "aero.csv"'
    )
    status, _, err, _ = run("optimize", "--scenario", str(path))
    line = one_line_error(err)
    assert status == 2 and "vehicle.aero_table_csv" in line and expected in line, err


def test_bad_values_and_a_scenario_without_cases(tmp_path):
    nan = scenario_file(tmp_path, "q_max_pa = 140000.0", "q_max_pa = nan", "nan.toml")
    low = scenario_file(tmp_path, "velocity_mps = 2000.0", "velocity_mps = 500.0", "low.toml")
    text = default_scenario_text()
    no_cases = tmp_path / "none.toml"
    no_cases.write_text(text[: text.index("[[cases]]")])
    expected = [
        (nan, ["optimize"], "constraints.q_max_pa: Input should be a finite number"),
        (low, ["optimize"], "target: its energy must be above the initial state's"),
        (no_cases, ["reproduce", "--out", str(tmp_path / "r")], "no [[cases]] to fly"),
    ]
    for path, command, message in expected:
        status, _, err, probe = run(*command, "--scenario", str(path), count_solvers=True)
        assert status == 2 and message in one_line_error(err), err
        assert probe[0] == 0  # refused before any solve


def test_converge_needs_at_least_one_step():
    status, _, err, _ = run("converge", "--steps", "0")
    assert status == 2 and "argument --steps: must be an integer >= 1, got '0'" in err


def test_results_are_readable_as_the_umask_says(tmp_path):
    from ascentguide.reporting.files import write_json

    old = os.umask(0o022)
    try:
        write_json(tmp_path / "r.json", {"a": 1})
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "r.json").stat().st_mode) == 0o644


@pytest.mark.slow
def test_a_flight_that_fails_its_requirements_fails_reproduce(tmp_path):
    # Two cases on a local Dask cluster, tracking only, with a 1 m altitude requirement
    # (tracking lands about 20 m low in both): exit 1, both rows marked, no traceback and no
    # Dask log on stderr, and the outcome kept in the histories.
    import xarray as xr

    text = default_scenario_text().replace("dr_f_m = 110.0", "dr_f_m = 1.0")
    text = text[: text.index("[[cases]]")] + "".join(
        block
        for block in ("[[cases]]" + b for b in text.split("[[cases]]")[1:])
        if '"case1"' in block or '"case4"' in block
    )
    path = tmp_path / "tight.toml"
    path.write_text(text)
    out = tmp_path / "results"
    status, stdout, err, _ = run(
        "reproduce", "--scenario", str(path), "--laws", "tracking", "--workers", "2", "--out", str(out)
    )
    assert status == 1, err
    assert "Traceback" not in err and "distributed" not in err
    assert stdout.count("FAIL terminal_miss: dr_f_m") == 2
    assert "0 of 2 flights pass the requirements; 2 FAIL" in stdout
    with xr.open_dataset(out / "histories.nc", engine="scipy") as ds:
        assert [int(v) for v in ds["outcome"].sel(law="tracking").values] == [2, 2]  # terminal_miss


def test_the_c_backend_without_a_compiler_is_refused_at_once(tmp_path, monkeypatch):
    # `[guidance] backend = "c"` compiles the cycle with the system's C compiler: with none
    # on PATH the scenario is refused in one line before any work, not in every flight.
    path = scenario_file(tmp_path, 'backend = "auto"', 'backend = "c"')
    monkeypatch.setenv("PATH", str(tmp_path))  # no cc, gcc or clang here
    status, _, err, probe = run("scenario", "--scenario", str(path), count_solvers=True)
    assert status == 2 and "guidance: backend = 'c' needs a C compiler" in one_line_error(err), err
    assert probe[0] == 0


def test_a_bug_exits_4_in_one_line_with_its_traceback_kept():
    # A crash is not a failed flight (exit 1): a script must be able to tell them apart.
    code = (
        "import sys, ascentguide.cli as cli\n"
        "def broken(args, scenario):\n"
        "    raise ZeroDivisionError('a bug')\n"
        "cli._cmd_scenario = broken\n"
        "sys.exit(cli.main(['scenario']))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    line = one_line_error(done.stderr)
    assert done.returncode == 4 and line and "internal error: ZeroDivisionError: a bug" in line, done.stderr
    kept = line.split("traceback in ")[1].rstrip(")")
    assert "ZeroDivisionError" in open(kept).read()
    os.remove(kept)


def test_a_scheduler_address_is_checked_before_any_work():
    status, _, err, probe = run("montecarlo", "--scheduler", "not-an-address")
    assert status == 2 and "argument --scheduler: must be a scheduler address" in err and probe is None


def test_a_command_runs_one_blas_thread_unless_told_otherwise(monkeypatch, capsys):
    # A flight's linear algebra is tiny: a second OpenBLAS thread doubled a drawn flight's CPU
    # time (2.55 s for 1.28 s of wall time) and bought nothing. A command sets one thread before
    # NumPy loads; a value the user set is kept.
    from ascentguide import cli

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert cli.main(["scenario"]) == 0
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1" and os.environ["OMP_NUM_THREADS"] == "2"
