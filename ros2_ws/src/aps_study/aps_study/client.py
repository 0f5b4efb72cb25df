"""The Dask client of a study: an external scheduler or an embedded LocalCluster, and a plain
ordered map over one (what the front ends ``aps-cohort`` and ``aps-study --days`` use)."""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable, Iterable

#: Log level of the embedded cluster's scheduler and worker processes. A task that raises is
#: logged by its worker at ERROR ("Compute Failed" and the task's traceback, on the study's
#: stderr); the client gets the same exception and records it once, as one line (the row's
#: ``error``, or the front end's one-line error), so only CRITICAL goes through.
WORKER_LOG_LEVEL = logging.CRITICAL


def open_client(scheduler: str | None = None, workers: int | None = None,
                dashboard: bool = False):
    """(client, cluster): a client of ``scheduler``, or of a new LocalCluster (cluster is
    None for an external scheduler; close both with :func:`close`)."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    n = workers or os.cpu_count() or 1
    # The scheduler's HTTP server (health and metrics routes) starts even without the
    # dashboard, by default on :8787: a second study on the machine then warns that the port
    # is taken. Without the dashboard it gets a free port.
    http = {} if dashboard else {"scheduler_kwargs": {"dashboard_address": "127.0.0.1:0"}}
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":8787" if dashboard else None,
                           silence_logs=WORKER_LOG_LEVEL, **http)
    return Client(cluster), cluster


def close(client, cluster) -> None:
    """Close the client and the embedded cluster (if any). A close that times out (a loaded
    machine: seen at load ~45 on 2 cores, after every task had finished) is reported, not
    raised: it must not throw away the results the caller already has."""
    for what, obj in (("client", client), ("cluster", cluster)):
        if obj is None:
            continue
        try:
            obj.close(timeout=10)
        except (TimeoutError, OSError) as exc:
            print(f"warning: closing the Dask {what} failed ({exc}); results are kept",
                  file=sys.stderr)


def map_local(fn: Callable, args: Iterable[tuple], workers: int, desc: str = "runs",
              progress: bool = True) -> list:
    """``[fn(*a) for a in args]`` on an embedded LocalCluster of ``workers`` processes, in
    order; the first task error is raised (the front ends' behaviour before the engine)."""
    from distributed import as_completed

    args = list(args)
    client, cluster = open_client(None, min(workers, max(len(args), 1)))
    bar = None
    try:
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(args), desc=desc, unit="run", file=sys.stderr,
                       mininterval=0.5)
        futs = [client.submit(fn, *a, pure=False) for a in args]
        index = {f.key: i for i, f in enumerate(futs)}
        out: list = [None] * len(args)
        for f in as_completed(futs):
            out[index[f.key]] = f.result()
            f.release()
            if bar is not None:
                bar.update(1)
        return out
    finally:
        if bar is not None:
            bar.close()
        close(client, cluster)
