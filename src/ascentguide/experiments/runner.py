"""Running independent tasks in parallel on a local Dask cluster, or in this process."""

from __future__ import annotations

import logging
import sys


def on_local_cluster(items, run, workers, on_done=None, verbose=False):
    """``run(item)`` for every item on a local Dask cluster of ``workers`` processes, in item order.

    ``on_done(item)`` is called as each finishes. Returns None if the cluster
    cannot start (no local sockets, say): the caller runs the items itself.
    Dask's logs are silenced unless ``verbose``.
    """
    from dask.distributed import Client, LocalCluster, as_completed

    level = logging.INFO if verbose else logging.CRITICAL
    if not verbose:
        for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=level,
        )
    except (OSError, TimeoutError) as err:
        print(f"ascentguide: no local Dask cluster ({err}); running in this process", file=sys.stderr)
        return None
    with cluster, Client(cluster) as client:
        futures = {client.submit(run, item, pure=False): i for i, item in enumerate(items)}
        done = {}
        for future in as_completed(futures):
            done[futures[future]] = future.result()  # a worker's exception is raised here
            if on_done is not None:
                on_done(items[futures[future]])
    return [done[i] for i in range(len(items))]
