"""Running independent jobs in parallel on Dask: a local cluster, or a running scheduler."""

from __future__ import annotations

import logging
import sys

from ..errors import UserError

#: how long to wait for a scheduler given by address before saying it cannot be reached
CONNECT_TIMEOUT_S = 20

DASK_LOGGERS = ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker")


def run_on_dask(jobs, done, workers=2, scheduler=None, verbose=False):
    """Run ``jobs`` (``(function, args)`` pairs), calling ``done(index, result)`` as each arrives.

    With ``scheduler`` (``tcp://host:port``) on that cluster; else on a local
    cluster of ``workers`` processes. Returns False, having run nothing, if
    no local cluster can start (no local sockets, say): the caller runs the
    jobs itself. Dask's logs are silenced unless ``verbose``; a job's
    exception is raised here.
    """
    from dask.distributed import Client, LocalCluster, as_completed

    if not verbose:
        for name in DASK_LOGGERS:
            logging.getLogger(name).setLevel(logging.CRITICAL)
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
            print(f"ascentguide: no local Dask cluster ({err}); running in this process", file=sys.stderr)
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
        futures = {client.submit(function, *args, pure=False): i for i, (function, args) in enumerate(jobs)}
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
