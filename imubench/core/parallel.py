"""Threads for the lock-step grid kernels and grid metric passes.

The settings of a grid are independent recursions, so a grid splits into chunks of settings
that threads run at the same time through kernels that release the GIL. Each chunk starts on
a multiple of the vector width, and every setting is computed by the same instructions
whichever chunk holds it: the result is the same, bit for bit, for any number of threads.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

__all__ = ["LANES", "THREADS_ENV", "close_pools", "grid_threads", "lane_chunks", "run_chunks"]

#: settings per vector register in the lock-step loops (AVX2: 4 float64); chunks start on it
LANES = 4

#: environment variable: threads for grid kernels and metric passes (default: usable CPUs)
THREADS_ENV = "IMUBENCH_THREADS"
_POOL: dict[tuple[int, int], ThreadPoolExecutor] = {}


def grid_threads() -> int:
    """Threads for a grid: ``$IMUBENCH_THREADS`` if set (≥ 1), else the CPUs this process may use."""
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
    # one pool per process and size: a forked child (a runner worker) must not inherit a pool
    # whose threads exist only in its parent
    key = (os.getpid(), len(parts))
    pool = _POOL.get(key)
    if pool is None:
        pool = _POOL[key] = ThreadPoolExecutor(max_workers=len(parts), thread_name_prefix="imubench-grid")
    for fut in [pool.submit(fn, lo, hi) for lo, hi in parts]:
        fut.result()


def close_pools() -> None:
    """Stop this process's idle grid threads (a command that ends without the interpreter's
    teardown, :func:`imubench.cli.common.exit_without_teardown`, needs no thread left running)."""
    for key in [k for k in _POOL if k[0] == os.getpid()]:
        _POOL.pop(key).shutdown(wait=True)
