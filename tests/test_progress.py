"""Progress and logs: log lines with an ETA where stderr is not a terminal, the CLI's log levels."""

import logging

import pytest

from ascentguide.cli import _log_to_stderr, parser
from ascentguide.experiments.runner import DASK_LOGGERS, _quiet
from ascentguide.reporting.progress import Progress


def test_progress_logs_a_line_every_twentieth_with_an_eta(caplog):
    # pytest's stderr is not a terminal: no bar, INFO lines through the package's logger
    with caplog.at_level(logging.INFO, logger="ascentguide"):
        progress = Progress(40, show=True)
        for k in range(40):
            progress.update(failed=k % 10 == 0)
        progress.close()
    lines = [r.getMessage() for r in caplog.records if r.name == "ascentguide.reporting.progress"]
    assert len(lines) == 20  # every second flight of 40
    assert lines[0].startswith("2 of 40 flights, 1 not passed, ") and lines[0].endswith(" s to go")
    assert lines[-1].startswith("40 of 40 flights, 4 not passed, ") and "to go" not in lines[-1]


def test_a_resumed_run_counts_from_where_it_was(caplog):
    with caplog.at_level(logging.INFO, logger="ascentguide"):
        progress = Progress(10, done=8, show=True)
        progress.update()
        progress.update()
    assert caplog.records[-1].getMessage().startswith("10 of 10 flights")
    assert Progress(10, show=False).logging is False  # nothing at all when not shown


@pytest.fixture
def package_logger():
    """The package's logger, its level and handlers restored after the test."""
    logger = logging.getLogger("ascentguide")
    level, handlers = logger.level, list(logger.handlers)
    yield logger
    logger.setLevel(level)
    logger.handlers[:] = handlers


@pytest.mark.parametrize(
    ("flags", "level"), [([], logging.INFO), (["-q"], logging.ERROR), (["-v"], logging.DEBUG)]
)
def test_quiet_and_verbose_set_the_package_loggers_level(flags, level, package_logger, capsys):
    args = parser().parse_args(["scenario", *flags])
    _log_to_stderr(args)
    assert package_logger.level == level
    _log_to_stderr(args)  # called twice (a test, a second main()): still one handler
    assert sum(getattr(h, "ascentguide_cli", False) for h in package_logger.handlers) == 1
    logging.getLogger("ascentguide.test").error("a record")  # one line on stderr as it is now
    assert capsys.readouterr().err == "ascentguide: a record\n"


def test_dask_is_quiet_only_while_the_jobs_run():
    loggers = [logging.getLogger(name) for name in DASK_LOGGERS]
    before = [logger.level for logger in loggers]
    loggers[0].setLevel(logging.WARNING)
    with _quiet(DASK_LOGGERS):
        assert all(logger.level == logging.CRITICAL for logger in loggers)
    assert loggers[0].level == logging.WARNING
    for logger, level in zip(loggers, before):
        logger.setLevel(level)


@pytest.mark.parametrize(("flags", "shown"), [(["--json"], True), (["--json", "-q"], False), ([], True)])
def test_a_campaign_shows_its_progress_on_stderr_with_json_too(flags, shown, tmp_path, monkeypatch, capsys):
    # --json keeps stdout for the summary; the progress goes to stderr (a nohup log) unless -q
    import json

    from ascentguide import cli
    from ascentguide.experiments import campaign

    seen = {}

    def fake(*args, show_progress, verbose):
        seen["show_progress"] = show_progress
        return {"wall_time_s": 0.0}

    monkeypatch.setattr(campaign, "run_campaign", fake)
    monkeypatch.setattr(cli, "format_campaign", lambda summary: "table")
    assert cli.main(["montecarlo", "--out", str(tmp_path / "c"), *flags]) == 0
    assert seen["show_progress"] is shown
    if "--json" in flags:
        assert json.loads(capsys.readouterr().out) == {"wall_time_s": 0.0}
