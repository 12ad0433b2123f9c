"""Where the runs of a batch execute: in this process, on a process pool, or on Dask.

:func:`iter_results` maps a module-level function over picklable payloads and yields the
results as they finish (any order). The routes:

* ``workers == 1`` and no scheduler: serially, in this process;
* ``workers > 1``: ``concurrent.futures.ProcessPoolExecutor`` with *spawned* workers (no
  fork of a parent that may hold threads: tqdm's monitor, dask, BLAS pools);
* ``scheduler`` = :data:`LOCAL_CLUSTER` (``"local"``): a ``dask.distributed.LocalCluster``
  of ``workers`` single-threaded worker processes on the loopback interface, no
  dashboard, started for this batch and closed after it;
* ``scheduler`` = an address (``tcp://host:8786``) or a ``dask.distributed.Client``: an
  existing cluster (the client is not closed when it was passed in).

The process pool stays the default: it needs no optional dependency and starts faster;
the local Dask cluster is the same engine a user scales out on, so it is the route to
test a cluster campaign on one machine. The function must be importable by the workers
(a module-level function of an installed module, not of a ``__main__`` script).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from .store import append_record

__all__ = ["LOCAL_CLUSTER", "iter_results", "local_cluster", "progress_bar", "run_pending"]

#: ``scheduler`` value that starts a dask.distributed.LocalCluster for the batch
LOCAL_CLUSTER = "local"

_DASK_MISSING = "the Dask routes (--scheduler, --dask) need dask.distributed: pip install -e '.[dask]'"


def _import_distributed():
    try:
        import dask.distributed as distributed
    except ImportError:
        raise ValueError(f"{_DASK_MISSING} (dask[distributed] not installed)") from None
    return distributed


def local_cluster(workers: int):
    """A ``dask.distributed.LocalCluster`` of ``workers`` worker processes, one thread
    each (the runs are CPU-bound Python; threads would share one GIL), on 127.0.0.1
    without a dashboard (no port beyond loopback is opened)."""
    distributed = _import_distributed()
    return distributed.LocalCluster(
        n_workers=max(1, int(workers)), threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, scheduler_port=0,
    )


def progress_bar(total: int, desc: str, enabled: bool = True):
    """A tqdm bar on stderr counting runs (None when disabled or tqdm is missing)."""
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the sim extra
        return None
    return tqdm(total=total, desc=desc, unit="run", disable=None, leave=True)


def _iter_serial(fn: Callable[[Any], Any], payloads: Sequence[Any]) -> Iterator[Any]:
    for p in payloads:
        yield fn(p)


def _iter_process_pool(fn: Callable[[Any], Any], payloads: Sequence[Any], workers: int) -> Iterator[Any]:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(fn, p) for p in payloads]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _iter_dask(fn: Callable[[Any], Any], payloads: Sequence[Any], scheduler: Any, workers: int) -> Iterator[Any]:
    distributed = _import_distributed()
    cluster = None
    if isinstance(scheduler, distributed.Client):
        client, own = scheduler, False
    elif scheduler == LOCAL_CLUSTER:
        cluster = local_cluster(workers)
        client, own = distributed.Client(cluster), True
    else:
        client, own = distributed.Client(scheduler), True
    try:
        stamp = time.time_ns()
        # pure=False with a unique key: a rerun of the same payload must run again, and two
        # batches on one cluster must not share results.
        futures = [client.submit(fn, p, pure=False, key=f"pcmpc-run-{i}-{stamp}") for i, p in enumerate(payloads)]
        try:
            for fut in distributed.as_completed(futures):
                yield fut.result()
                fut.release()  # a finished result is in the store: free the worker's memory
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own:
            client.close()
        if cluster is not None:
            cluster.close()


def iter_results(
    fn: Callable[[Any], Any], payloads: Sequence[Any], *, workers: int = 1, scheduler: Any = None
) -> Iterator[Any]:
    """Yield ``fn(p)`` for every payload, as each finishes (module docstring for the
    routes). ``workers``: processes of the pool or of the local cluster (>= 1). Raises
    ValueError when a Dask route is asked for without dask.distributed installed."""
    if not payloads:
        return iter(())
    if scheduler is not None:
        return _iter_dask(fn, payloads, scheduler, workers)
    if workers <= 1:
        return _iter_serial(fn, payloads)
    return _iter_process_pool(fn, payloads, workers)


def run_pending(
    fn: Callable[[Any], dict], pending: Sequence[Any], store: Path, *, workers: int | None, scheduler: Any,
    progress: bool, desc: str, label: Callable[[dict], str], on_record: Callable[[dict], None] | None = None,
) -> dict[str, dict]:
    """Run ``fn`` on every pending spec (objects with ``to_dict()``) by :func:`iter_results`,
    appending each record to the JSONL ``store`` as it finishes; returns the new records by
    key. ``workers``: None = every core, capped at the number of runs. Specs stay objects
    in this process and go to worker processes as plain dicts. ``label(rec)``: the
    progress bar's postfix."""
    w = workers or os.cpu_count() or 1
    w = max(1, min(w, len(pending))) if pending else 1
    bar = progress_bar(len(pending), desc, progress)
    new: dict[str, dict] = {}
    try:
        payloads = pending if (w == 1 and scheduler is None) else [p.to_dict() for p in pending]
        for rec in iter_results(fn, payloads, workers=w, scheduler=scheduler):
            append_record(store, rec)
            new[rec["key"]] = rec
            if on_record is not None:
                on_record(rec)
            if bar is not None:
                bar.set_postfix_str(label(rec), refresh=False)
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return new
