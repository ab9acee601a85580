"""Executors: where groups of jobs run. One interface, the same rows bit for bit whichever is used.

- ``serial``: in this process (debugging).
- ``process``: a pool of ``jobs`` worker processes on this machine (default; forked from a warm
  fork server on Linux, spawned elsewhere: :func:`pool_context`).
- ``dask``: a dask.distributed cluster (``scheduler="tcp://HOST:PORT"``), or a LocalCluster here.

Each task is one trial's jobs: the worker loads the trial itself, so no dataset travels through
a scheduler, and each worker holds at most a couple of trials in memory at a time.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from ..core.errors import UsageError
from .execute import failed_row, run_jobs
from .plan import Job

__all__ = ["EXECUTORS", "ExecutorLost", "START_METHOD_ENV", "execute", "default_jobs", "pool_context", "start_method",
           "start_pool_server", "stop_pool_server"]

EXECUTORS = ("serial", "process", "dask")
Rows = list[dict[str, Any]]


def default_jobs() -> int:
    """Worker count: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


#: the state a fork server was started in (environment, working directory, import path): its
#: workers inherit it, so a pool made after any of them changed spawns its workers instead
_SERVER_STATE: list[tuple] = []


def _process_state() -> tuple:
    return (tuple(sorted(os.environ.items())), os.getcwd(), tuple(sys.path))


#: environment variable: ``spawn`` starts every pool worker as a fresh interpreter (the default,
#: ``forkserver``, forks them from a warm server on Linux; see :func:`pool_context`)
START_METHOD_ENV = "IMUBENCH_START_METHOD"
START_METHODS = ("forkserver", "spawn")


def _foreign_server() -> bool:
    """Whether this process already runs a fork server that imubench did not start (one per
    process, started by other code with its own preload list and environment)."""
    return _server_pid() is not None


def _server_pid() -> int | None:
    """The pid of this process's fork server (multiprocessing's private record), or None."""
    from multiprocessing import forkserver

    return getattr(getattr(forkserver, "_forkserver", None), "_forkserver_pid", None)


def start_method() -> str:
    """``$IMUBENCH_START_METHOD`` (default ``forkserver``); a UsageError naming it when it is neither."""
    wanted = os.environ.get(START_METHOD_ENV, "").strip().lower() or "forkserver"
    if wanted not in START_METHODS:
        raise UsageError(f"${START_METHOD_ENV} must be one of {', '.join(START_METHODS)}, got "
                         f"{os.environ[START_METHOD_ENV]!r}")
    return wanted


def pool_context() -> mp.context.BaseContext:
    """The start method of the process pool's workers.

    On Linux a fork server that has imported the job modules and initialised numba
    (:mod:`imubench.runner.warm`) once; each worker is a fork of it, so n workers pay that
    start-up (~0.8 s of CPU) once, not n times. A forked worker carries the environment, working
    directory and import path of the moment the server started (the first pool of this
    process), so once any of them has changed, on other systems, and with
    ``$IMUBENCH_START_METHOD=spawn``, workers are spawned: a fresh interpreter each."""
    wanted = start_method()
    if wanted == "spawn" or not sys.platform.startswith("linux") or "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    state = _process_state()
    if not _SERVER_STATE:
        if _foreign_server():
            return mp.get_context("spawn")
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["__main__", "imubench.runner.warm"])
        _SERVER_STATE.append(state)
        _launch_server()
        return ctx
    if _SERVER_STATE[0] != state:
        return mp.get_context("spawn")
    _launch_server()
    return mp.get_context("forkserver")


#: environment variable the fork server is started with: the values its :func:`_launch_server`
#: changed, as they were (JSON; :mod:`imubench.runner.warm` puts them back in the server)
SERVER_ENV_RESTORE = "IMUBENCH_SERVER_ENV_RESTORE"


def _launch_server() -> None:
    """Start the fork server (if it is not running) with this process's import path.

    Python 3.11's fork server is ``python -c …``: it ignores the import path it is sent and
    starts with the working directory first, so an ``imubench/`` folder (a checkout of another
    version) or a ``numpy.py`` where the command was typed would be what the workers import,
    not what this process runs. It is started here with ``PYTHONSAFEPATH=1`` (no working
    directory) and ``PYTHONPATH`` = this process's ``sys.path``, which the server (in
    :mod:`imubench.runner.warm`) takes off its environment again, so its workers see the
    environment of this process. A server that runs already is left as it is (no environment is
    touched: another thread may be reading it)."""
    from multiprocessing import forkserver

    pid = _server_pid()
    if pid is not None:
        try:
            os.kill(pid, 0)
            return
        except OSError:  # gone: ensure_running below reaps it and starts a new one
            pass
    changed = {"PYTHONSAFEPATH": "1",
               "PYTHONPATH": os.pathsep.join(p or os.getcwd() for p in sys.path)}
    old = {k: os.environ.get(k) for k in changed}
    os.environ.update(changed, **{SERVER_ENV_RESTORE: json.dumps(old)})
    try:
        forkserver.ensure_running()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        os.environ.pop(SERVER_ENV_RESTORE, None)


def start_pool_server() -> bool:
    """Start the pool's fork server now, before the pool is made: it imports the job modules and
    initialises numba (:mod:`imubench.runner.warm`, ~0.8 s of CPU) on a second CPU while this
    process goes on planning (:func:`imubench.runner.api.run` calls it at the first job it has
    to compute; a run served from the cache starts none). Only where the pool would fork from it
    (Linux, the ``forkserver`` start method, no other code's server) and when this process may
    use two CPUs or more. Returns whether it started one; :func:`stop_pool_server` stops it."""
    if default_jobs() < 2 or start_method() != "forkserver" or _SERVER_STATE:
        return False
    return pool_context().get_start_method() == "forkserver"  # which starts it (_launch_server)


def stop_pool_server() -> None:
    """Kill the fork server imubench started in this process, if any, and forget it (a later
    pool starts a new one). The CLI calls it once its run's pools are done: left alone, the
    server would go on importing on a CPU beside the report when nothing was computed, and after
    the command exits it notices that its parent has gone and tears its interpreter down
    (numba, scipy: ~0.3 s), holding the terminal or pipe that the command's output goes to open
    until then. Workers already forked from it are not affected."""
    if not _SERVER_STATE:
        return
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    pid = getattr(server, "_forkserver_pid", None)
    if pid is None or not hasattr(server, "_stop"):
        return
    try:
        os.kill(pid, signal.SIGKILL)
    except OSError:  # gone already
        pass
    server._stop()  # reaps it and forgets it
    _SERVER_STATE.clear()


def _job_text(job: Job) -> str:
    return f"{job.estimator.label} on {job.trial.key}"


def _rows_or_failure(fut: Any, group: list[Job]) -> Rows:
    """A task's rows. If the worker died (a native abort, killed, lost), each job of the group
    is a failed row saying so, naming the job when the group was that job alone; any other
    exception out of a task is that task's error, not a lost worker."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - BrokenProcessPool, KilledWorker, …
        what = f"{type(exc).__name__}: {exc}"
        if _worker_died(exc):
            where = f" while running {_job_text(group[0])}" if len(group) == 1 else ""
            reason = f"worker lost{where} ({what})"
        else:
            reason = f"error in the worker: {what}"
        return [failed_row(job, reason) for job in group]


def _worker_died(exc: BaseException) -> bool:
    """Whether ``exc`` says the process running the task died (not that the task raised)."""
    return isinstance(exc, BrokenProcessPool) or type(exc).__name__ in ("KilledWorker", "CommClosedError")


def _serial(groups: list[list[Job]], context: dict, **_: Any) -> Iterator[Rows]:
    for g in groups:
        yield run_jobs(g, context)


def _process(groups: list[list[Job]], context: dict, jobs: int | None = None, **_: Any) -> Iterator[Rows]:
    """A process pool (:func:`pool_context`). If a worker dies (a crash in native code, the OOM killer), the
    pool breaks and every unfinished task with it: those are retried in a fresh pool, then job by
    job, each in a process of its own, so only the job that really kills its worker ends up
    failed ("worker lost while running …"), and the other jobs of its trial get their results."""
    n = min(jobs or default_jobs(), len(groups)) or 1
    pending, attempt = list(groups), 0
    while pending:
        if attempt < 2:
            batches = [pending]
            workers = n
        else:
            batches = [[[job]] for g in pending for job in g]
            workers = 1
        broken: list[list[Job]] = []
        for batch in batches:
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=pool_context())
            try:
                futures = {pool.submit(run_jobs, g, context): g for g in batch}
                for fut in as_completed(futures):
                    if isinstance(fut.exception(), BrokenProcessPool) and attempt < 2:
                        broken.append(futures[fut])
                    else:
                        yield _rows_or_failure(fut, futures[fut])
            except BaseException:
                _stop_pool(pool)
                raise
            # every result is in: the workers exit (interpreter teardown, ~0.25 s) while the caller
            # writes its tables, instead of before
            pool.shutdown(wait=False)
        pending, attempt = broken, attempt + 1


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now (an interrupted run): cancel what has not started, kill the workers."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.kill()
    for proc in procs:
        proc.join(timeout=5)


class ExecutorLost(RuntimeError):
    """The executor cannot go on (the Dask scheduler is gone, no workers within ``--timeout``);
    the jobs not yet returned are neither run nor failed: the run stops, resumable."""


def _path_problems(paths: dict[str, list[str]]) -> list[str]:
    """Run on each Dask worker: which of ``{"read": [...], "write": [...]}`` it cannot use, with why."""
    out = []
    for mode, items in paths.items():
        for path in items:
            p = Path(path)
            probe = p if p.exists() or mode == "read" else next((a for a in p.parents if a.exists()), p)
            if not probe.exists():
                out.append(f"{path}: does not exist on the worker")
            elif not os.access(probe, (os.R_OK | os.X_OK) if mode == "read" else (os.W_OK | os.X_OK)):
                out.append(f"{path}: not {'readable' if mode == 'read' else 'writable'} by the worker "
                           f"(uid {os.getuid()})")
    return out


def _check_worker_paths(client: Any, groups: list[list[Job]], context: dict) -> None:
    """Refuse to submit when a worker cannot read the data roots or write the cache / estimates."""
    paths = {"read": sorted({g[0].trial.data_root for g in groups if g and g[0].trial.data_root}),
             "write": [p for p in (context.get("cache_dir"), context.get("estimates_dir")) if p]}
    for worker, problems in client.run(_path_problems, paths).items():
        if problems:
            raise UsageError(f"Dask worker {worker} cannot use the run's paths: {'; '.join(problems)}")


def _n_workers(client: Any) -> int:
    """Workers the scheduler knows now (an RPC: raises when the scheduler is gone)."""
    return len(client.nthreads())


def _dask(groups: list[list[Job]], context: dict, jobs: int | None = None, scheduler: str | None = None,
          timeout: float | None = None, poll_s: float = 1.0, **_: Any) -> Iterator[Rows]:
    """Tasks on a Dask cluster. A task whose worker died (``KilledWorker``) is run again job by job,
    one at a time once the rest is done, so only the job that kills a worker fails. With no worker
    connected it says so ("waiting for workers (0 connected) since …") and, with ``timeout``,
    gives up after that long; a lost scheduler raises :class:`ExecutorLost` (the rows already
    returned stay, the run is resumable)."""
    from dask.distributed import Client, LocalCluster, wait

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=jobs or default_jobs(), threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    futures: list[Any] = []
    try:
        _check_worker_paths(client, groups, context)
        futures = client.map(run_jobs, groups, context=context, pure=False)
        owner = {f.key: g for f, g in zip(futures, groups, strict=True)}
        pending, idle_since = set(futures), None
        suspects: list[list[Job]] = []
        alone: set[str] = set()
        while pending or suspects:
            if suspects and not pending:
                single = client.submit(run_jobs, suspects[0], context=context, pure=False)
                owner[single.key] = suspects.pop(0)
                alone.add(single.key)
                futures.append(single)
                pending.add(single)
            try:
                wait(list(pending), timeout=poll_s, return_when="FIRST_COMPLETED")
            except Exception:  # noqa: BLE001 - TimeoutError (nothing finished yet), cancelled futures: below
                pass
            done = {f for f in pending if f.status != "pending"}
            pending -= done
            cancelled = False
            for fut in done:
                group = owner[fut.key]
                if fut.status == "cancelled":  # the scheduler dropped it: lost, not failed
                    cancelled = True
                elif fut.status == "error" and _worker_died(fut.exception()) and fut.key not in alone:
                    # its worker died (it, or a task beside it, killed it): run its jobs again one at
                    # a time, nothing else on the cluster then, so the one that kills a worker is found
                    suspects.extend([job] for job in group)
                else:
                    yield _rows_or_failure(fut, group)
            if cancelled:
                raise ExecutorLost("scheduler lost (the connection closed and unfinished tasks were dropped)")
            if not pending:
                continue
            try:
                n = _n_workers(client)
            except Exception as exc:  # noqa: BLE001 - OSError, CommClosedError, TimeoutError, …
                raise ExecutorLost(f"scheduler lost ({type(exc).__name__}: {exc})") from None
            if n:
                idle_since = None
                continue
            if idle_since is None:
                idle_since = time.time()
                stamp = time.strftime("%H:%M:%S", time.localtime(idle_since))
                print(f"imubench: waiting for workers (0 connected) since {stamp}; {len(pending)} tasks pending"
                      + (f", giving up after --timeout {timeout:g} s" if timeout else ""), file=sys.stderr, flush=True)
            elif timeout and time.time() - idle_since > timeout:
                raise ExecutorLost(f"no Dask worker connected for {timeout:g} s (--timeout)")
    finally:
        if futures and client.status == "running":
            try:
                client.cancel(futures)
            except Exception:  # noqa: BLE001 - the scheduler may be gone already
                pass
        for closing in (client, cluster):
            try:
                if closing is not None:
                    closing.close(timeout=5)
            except Exception:  # noqa: BLE001 - a cluster that does not close in time is left to exit with us
                pass


_IMPL: dict[str, Callable[..., Iterator[Rows]]] = {"serial": _serial, "process": _process, "dask": _dask}


def execute(executor: str, groups: list[list[Job]], context: dict, **options: Any) -> Iterator[Rows]:
    """Yield the rows of each group as it finishes (in completion order)."""
    if executor not in _IMPL:
        raise UsageError(f"unknown executor '{executor}'; valid executors: {', '.join(EXECUTORS)}")
    return _IMPL[executor](groups, context, **options)
