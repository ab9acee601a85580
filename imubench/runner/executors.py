"""Executors: where groups of jobs run. One interface, the same rows bit for bit whichever is used.

- ``serial``: in this process (debugging).
- ``process``: a pool of ``jobs`` worker processes on this machine (default; spawn start method).
- ``dask``: a dask.distributed cluster (``scheduler="tcp://HOST:PORT"``), or a LocalCluster here.

Each task is one trial's jobs: the worker loads the trial itself, so no dataset travels through
a scheduler, and each worker holds at most a couple of trials in memory at a time.
"""
from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterator

from ..core.errors import UsageError
from .execute import failed_row, run_jobs
from .plan import Job

__all__ = ["EXECUTORS", "execute", "default_jobs"]

EXECUTORS = ("serial", "process", "dask")
Rows = list[dict[str, Any]]


def default_jobs() -> int:
    """Worker count: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def _rows_or_failure(fut: Any, group: list[Job]) -> Rows:
    """A task's rows; if the worker itself died (crash, killed, lost), every job of the group
    becomes a failed row with the reason, and the run goes on."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - BrokenProcessPool, KilledWorker, …
        return [failed_row(job, f"worker lost: {type(exc).__name__}: {exc}") for job in group]


def _serial(groups: list[list[Job]], context: dict, **_: Any) -> Iterator[Rows]:
    for g in groups:
        yield run_jobs(g, context)


def _process(groups: list[list[Job]], context: dict, jobs: int | None = None, **_: Any) -> Iterator[Rows]:
    """A spawn-based process pool. If a worker dies (a crash in native code, the OOM killer), the
    pool breaks and every unfinished task with it: those are retried in a fresh pool, then each
    in a process of its own, so only the task that really kills its worker ends up failed."""
    n = min(jobs or default_jobs(), len(groups)) or 1
    pending, attempt = list(groups), 0
    while pending:
        if attempt < 2:
            batches = [pending]
            workers = n
        else:
            batches = [[g] for g in pending]
            workers = 1
        broken: list[list[Job]] = []
        for batch in batches:
            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
                futures = {pool.submit(run_jobs, g, context): g for g in batch}
                try:
                    for fut in as_completed(futures):
                        if isinstance(fut.exception(), BrokenProcessPool) and attempt < 2:
                            broken.append(futures[fut])
                        else:
                            yield _rows_or_failure(fut, futures[fut])
                except BaseException:
                    for fut in futures:
                        fut.cancel()
                    raise
        pending, attempt = broken, attempt + 1


def _dask(groups: list[list[Job]], context: dict, jobs: int | None = None, scheduler: str | None = None,
          **_: Any) -> Iterator[Rows]:
    from dask.distributed import Client, LocalCluster, as_completed as dask_completed

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=jobs or default_jobs(), threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    try:
        futures = client.map(run_jobs, groups, context=context, pure=False)
        owner = {f.key: g for f, g in zip(futures, groups)}
        for fut in dask_completed(futures):
            yield _rows_or_failure(fut, owner[fut.key])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


_IMPL: dict[str, Callable[..., Iterator[Rows]]] = {"serial": _serial, "process": _process, "dask": _dask}


def execute(executor: str, groups: list[list[Job]], context: dict, **options: Any) -> Iterator[Rows]:
    """Yield the rows of each group as it finishes (in completion order)."""
    if executor not in _IMPL:
        raise UsageError(f"unknown executor '{executor}'; valid executors: {', '.join(EXECUTORS)}")
    return _IMPL[executor](groups, context, **options)
