"""Compiled kernels: ``numba.njit`` with an on-disk cache that never serves stale machine code.

numba's own ``cache=True`` checks only the source file of the decorated function, so a kernel
that calls a helper from another module (``exp_half_step`` in ``estimators/classical/_common.py``)
kept running the old helper after an edit. :func:`njit` stores every imubench kernel under
``$IMUBENCH_NUMBA_CACHE/<code hash>/`` (default ``~/.cache/imubench/numba/``): other source,
other directory. Where that directory cannot be written, kernels compile in every process.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba

from .codehash import code_hash

__all__ = ["NUMBA_CACHE_ENV", "kernel_cache_dir", "njit"]

NUMBA_CACHE_ENV = "IMUBENCH_NUMBA_CACHE"
_USABLE: dict[Path, bool] = {}


def kernel_cache_dir() -> Path:
    """Where this code version's compiled kernels live."""
    base = os.environ.get(NUMBA_CACHE_ENV)
    return (Path(base) if base else Path.home() / ".cache" / "imubench" / "numba") / code_hash()


def _usable(path: Path) -> bool:
    if path not in _USABLE:
        try:
            path.mkdir(parents=True, exist_ok=True)
            _USABLE[path] = os.access(path, os.W_OK | os.X_OK)
        except OSError:
            _USABLE[path] = False
    return _USABLE[path]


def njit(**options: Any) -> Callable[[Callable], Any]:
    """``numba.njit(cache=True, **options)`` with the cache in :func:`kernel_cache_dir` (no cache
    when that directory is not writable, never numba's in-tree ``__pycache__``)."""
    def decorate(fn: Callable) -> Any:
        path = kernel_cache_dir()
        if not _usable(path):
            return numba.njit(cache=False, **options)(fn)
        old = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(path)  # read once, when the dispatcher's cache is created
        try:
            return numba.njit(cache=True, **options)(fn)
        finally:
            numba.config.CACHE_DIR = old
    return decorate
