"""Running independent jobs in parallel on Dask: a local cluster, or a running scheduler."""

from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass

from ..errors import UserError

_log = logging.getLogger(__name__)

#: how long to wait for a scheduler given by address before saying it cannot be reached
CONNECT_TIMEOUT_S = 20

DASK_LOGGERS = ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker")


@dataclass(frozen=True)
class After:
    """A job's argument that is the result of the earlier job ``index``: the job waits for it."""

    index: int


def run_here(jobs, done):
    """Run ``jobs`` in this process, in order, as :func:`run_on_dask` does on a cluster."""
    results = []
    for i, (function, args) in enumerate(jobs):
        results.append(function(*(results[a.index] if isinstance(a, After) else a for a in args)))
        done(i, results[-1])


def run_on_dask(jobs, done, workers=2, scheduler=None, verbose=False):
    """Run ``jobs`` (``(function, args)`` pairs), calling ``done(index, result)`` as each arrives.

    An argument :class:`After` ``(i)`` is job ``i``'s result (``i`` before the job): the job
    runs once that one has, on whichever worker, its result sent there.

    With ``scheduler`` (``tcp://host:port``) on that cluster; else on a local
    cluster of ``workers`` processes. Returns False, having run nothing, if
    no local cluster can start (no local sockets, say): the caller runs the
    jobs itself. Dask's logs are silenced while the jobs run unless
    ``verbose`` (their levels are restored after); a job's exception is raised here.
    """
    with contextlib.nullcontext() if verbose else _quiet(DASK_LOGGERS):
        return _run(jobs, done, workers, scheduler, verbose)


@contextlib.contextmanager
def _quiet(names):
    """The loggers ``names`` at CRITICAL for the block, their own levels again after it."""
    loggers = [logging.getLogger(name) for name in names]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


def _run(jobs, done, workers, scheduler, verbose):
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        try:
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                # a free port: with None distributed still binds its HTTP server to 8787 and
                # warns on stderr when another cluster (a second campaign) holds it
                dashboard_address=":0",
                silence_logs=logging.INFO if verbose else logging.CRITICAL,
            )
        except (OSError, TimeoutError) as err:
            _log.warning("no local Dask cluster (%s); running in this process", err)
            return False
    if cluster is not None:
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            raise UserError(
                f"--scheduler {scheduler}: cannot connect within {CONNECT_TIMEOUT_S} s "
                f"({type(err).__name__}: {err}); give a running Dask scheduler as tcp://host:port"
            ) from None
    try:
        futures, submitted = {}, []
        for i, (function, args) in enumerate(jobs):
            inputs = (submitted[a.index] if isinstance(a, After) else a for a in args)
            submitted.append(client.submit(function, *inputs, pure=False))
            futures[submitted[-1]] = i
        del submitted  # the scheduler keeps each job's inputs while a job waits for them
        for future in as_completed(list(futures)):
            done(futures.pop(future), future.result())
            # released once handed over (written to disk by ``done``): a worker lost later
            # takes only unfinished jobs with it, not results the scheduler would recompute
            future.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return True
