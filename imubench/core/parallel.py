"""Threads for the lock-step grid kernels and grid metric passes.

The settings of a grid are independent recursions, so a grid splits into chunks of settings
that threads run at the same time through kernels that release the GIL. Each chunk starts on
a multiple of the vector width, and every setting is computed by the same instructions
whichever chunk holds it: the result is the same, bit for bit, for any number of threads.

A grid search over many trials runs whole trials on the threads instead (:func:`map_threads`,
each trial's chunks in one thread, :func:`threads_here`): a chunk of all the settings keeps the
vector loops long (BROAD, 32 settings against 16 per chunk: 8.5 against 10.1 ns per filter
update, 10.3 against 16.7 ns per sample and setting of the metric pass).
"""
from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from contextlib import contextmanager
from typing import Any, TypeVar

__all__ = ["LANES", "THREADS_ENV", "close_pools", "grid_threads", "lane_chunks", "map_threads", "run_chunks",
           "threads_here"]

T = TypeVar("T")

#: settings per vector register in the lock-step loops (AVX2: 4 float64); chunks start on it
LANES = 4

#: environment variable: threads for grid kernels and metric passes (default: usable CPUs)
THREADS_ENV = "IMUBENCH_THREADS"
_POOL: dict[tuple[int, int, str], ThreadPoolExecutor] = {}
_HERE = threading.local()


def grid_threads() -> int:
    """Threads for a grid: the :func:`threads_here` of the calling thread, else
    ``$IMUBENCH_THREADS`` if set (≥ 1), else the CPUs this process may use."""
    here = getattr(_HERE, "threads", None)
    if here is not None:
        return here
    raw = os.environ.get(THREADS_ENV, "").strip()
    if raw:
        try:
            n = int(raw)
        except ValueError:
            raise ValueError(f"${THREADS_ENV} must be a whole number of threads, got {raw!r}") from None
        if n < 1:
            raise ValueError(f"${THREADS_ENV} must be >= 1, got {n}")
        return n
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def lane_chunks(n: int, chunks: int, lanes: int) -> list[tuple[int, int]]:
    """``[0, n)`` as at most ``chunks`` contiguous ``(lo, hi)`` ranges of near-equal size whose
    starts are multiples of ``lanes`` (whole vector registers per chunk)."""
    groups = -(-n // lanes)
    chunks = max(1, min(chunks, groups))
    bounds = [min(n, (groups * i // chunks) * lanes) for i in range(chunks + 1)]
    return [(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True) if hi > lo]


def run_chunks(fn: Callable[[int, int], None], n: int, lanes: int, threads: int | None = None) -> None:
    """Call ``fn(lo, hi)`` on the :func:`lane_chunks` of ``n`` settings, one per thread
    (``threads`` default :func:`grid_threads`); in the calling thread when one chunk.
    ``fn`` must write disjoint outputs per chunk (and release the GIL to run in parallel)."""
    parts = lane_chunks(n, threads or grid_threads(), lanes)
    if len(parts) <= 1:
        for lo, hi in parts:
            fn(lo, hi)
        return
    pool = _pool(len(parts))
    for fut in [pool.submit(fn, lo, hi) for lo, hi in parts]:
        fut.result()


def _pool(size: int, kind: str = "grid") -> ThreadPoolExecutor:
    """This process's pool of ``size`` threads for ``kind`` of work (chunks, or the tasks of
    :func:`map_threads`, whose chunks never use a pool: they run in the task's thread). One per
    process: a forked child (a runner worker) must not inherit a pool whose threads exist only
    in its parent."""
    key = (os.getpid(), size, kind)
    pool = _POOL.get(key)
    if pool is None:
        pool = _POOL[key] = ThreadPoolExecutor(max_workers=size, thread_name_prefix=f"imubench-{kind}")
    return pool


@contextmanager
def threads_here(n: int | None) -> Iterator[None]:
    """Within the block, :func:`grid_threads` is ``n`` in the calling thread (None: unchanged)."""
    old = getattr(_HERE, "threads", None)
    _HERE.threads = n if n is not None else old
    try:
        yield
    finally:
        _HERE.threads = old


def map_threads(fn: Callable[[T], Any], items: Sequence[T], threads: int,
                done: Callable[[int, T, Any], None] | None = None) -> list[Any]:
    """``[fn(x) for x in items]`` with up to ``threads`` items at a time, each in one thread whose
    grid chunks run in that thread (:func:`threads_here` 1); ``fn`` must release the GIL to gain.
    ``done(i, item, result)`` is called in the calling thread as items finish. Should an item
    raise, the items not started are cancelled and, once the others have ended, the error of the
    first failed item in ``items`` order is raised."""
    if threads <= 1 or len(items) <= 1:
        out = []
        for i, x in enumerate(items):
            out.append(fn(x))
            if done:
                done(i, x, out[-1])
        return out

    def task(x: T) -> Any:
        with threads_here(1):
            return fn(x)

    pool = _pool(min(threads, len(items)), "task")
    futures = [pool.submit(task, x) for x in items]
    index = {f: i for i, f in enumerate(futures)}
    pending = set(futures)
    try:
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            if any(f.exception() is not None for f in finished):
                for f in pending:
                    f.cancel()
                wait(pending)
                break
            for f in sorted(finished, key=index.get):
                if done:
                    done(index[f], items[index[f]], f.result())
    except BaseException:  # Ctrl-C, or ``done`` raised: start nothing more
        for f in futures:
            f.cancel()
        raise
    for f in futures:
        if f.done() and not f.cancelled() and f.exception() is not None:
            raise f.exception()
    return [f.result() for f in futures]


def close_pools() -> None:
    """Stop this process's idle grid threads (a command that ends without the interpreter's
    teardown, :func:`imubench.cli.common.exit_without_teardown`, needs no thread left running)."""
    for key in [k for k in _POOL if k[0] == os.getpid()]:
        _POOL.pop(key).shutdown(wait=True)
