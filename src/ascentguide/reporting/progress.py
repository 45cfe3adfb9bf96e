"""Progress of long work: a bar on a terminal, log lines with an ETA elsewhere (a nohup log, a batch job)."""

from __future__ import annotations

import logging
import sys
import time

_log = logging.getLogger(__name__)
LINES = 20  # log lines over a whole run, when stderr is not a terminal


class Progress:
    """Count finished items of ``total``: a tqdm bar on a terminal; else, through the package's
    logger (INFO), a line every twentieth of the run with done/total, failures, elapsed and ETA.

    Parameters
    ----------
    total : int
        Items in the whole run.
    done : int
        Items already finished (a resumed run); the ETA is measured on the others.
    unit : str
        What an item is, in the bar and the lines.
    show : bool
        False: nothing at all.
    """

    def __init__(self, total, done=0, unit="flight", show=True):
        from tqdm import tqdm

        self.total, self.done, self.unit, self.failures = total, done, unit, 0
        self.terminal = show and sys.stderr.isatty()
        self.logging = show and not self.terminal
        self._start, self._first = time.perf_counter(), done
        self._every = max(1, total // LINES)
        self._bar = tqdm(total=total, initial=done, unit=unit, disable=not self.terminal, leave=False)

    def update(self, count=1, failed=0):
        """``count`` more items finished, ``failed`` of them not passed."""
        self.done += count
        self.failures += failed
        self._bar.set_postfix(failures=self.failures, refresh=False)
        self._bar.update(count)
        if self.logging and (
            self.done // self._every > (self.done - count) // self._every or self.done == self.total
        ):
            _log.info(self.line())

    def line(self):
        """``"120 of 230 flights, 2 not passed, 95 s, 87 s to go"``."""
        elapsed = time.perf_counter() - self._start
        flown = self.done - self._first
        left = elapsed / flown * (self.total - self.done) if flown else float("nan")
        eta = "" if self.done >= self.total else f", {left:.0f} s to go"
        done = int(self.done)  # a flight in progress counts in fractions
        return f"{done} of {self.total} {self.unit}s, {self.failures} not passed, {elapsed:.0f} s{eta}"

    def close(self):
        self._bar.close()
