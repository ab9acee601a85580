"""Compiled kernels: ``numba.njit`` with an on-disk cache that never serves stale machine code,
and numba imported only when a kernel first runs.

numba's own ``cache=True`` checks only the source file of the decorated function, so a kernel
that calls a helper from another module (``exp_half_step`` in ``estimators/classical/_common.py``)
kept running the old helper after an edit. :func:`njit` stores every imubench kernel under
``$IMUBENCH_NUMBA_CACHE/<code hash>/`` (default ``~/.cache/imubench/numba/``): other source,
other directory. Where that directory cannot be written, kernels compile in every process.

:func:`njit` returns a :class:`Kernel`: importing a module of kernels does not import numba
(0.3-0.5 s); the first call (or attribute access, e.g. ``.signatures``) creates numba's
dispatcher. A kernel calling another kernel works as with numba's own (numba types a
:class:`Kernel` as its dispatcher), so a warm re-run whose every job is cached never loads numba.
"""
from __future__ import annotations

import functools
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .codehash import code_hash

__all__ = ["NUMBA_CACHE_ENV", "Kernel", "kernel_cache_dir", "njit"]

NUMBA_CACHE_ENV = "IMUBENCH_NUMBA_CACHE"
_USABLE: dict[Path, bool] = {}
_TYPED: list[bool] = []  # whether numba knows how to type a Kernel (registered on first use)
#: held while a dispatcher is created: numba reads the process-wide CACHE_DIR then (twice), so two
#: threads' first calls (grid chunks) must not interleave their set-and-restore of it
_CREATING = threading.Lock()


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


def _numba():
    """numba, with :class:`Kernel` typed as its dispatcher (a kernel passed to or called from another)."""
    import numba
    from numba.extending import typeof_impl

    if not _TYPED:
        typeof_impl.register(Kernel)(lambda val, c: typeof_impl(val.dispatcher, c))
        _TYPED.append(True)
    return numba


class Kernel:
    """A function compiled by numba (``njit(cache=True, **options)``, cached in
    :func:`kernel_cache_dir`) when first called; ``py_func`` is the Python function."""

    def __init__(self, fn: Callable, options: dict[str, Any]):
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.options = options
        self._dispatcher: Any = None

    @property
    def dispatcher(self) -> Any:
        """numba's dispatcher of this kernel (created on first use; compiles on its first call)."""
        if self._dispatcher is None:
            with _CREATING:
                if self._dispatcher is None:
                    self._dispatcher = self._create()
        return self._dispatcher

    def _create(self) -> Any:
        numba = _numba()
        path = kernel_cache_dir()
        if not _usable(path):
            return numba.njit(cache=False, **self.options)(self.py_func)
        old = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(path)  # read when the dispatcher's cache is created
        try:
            return numba.njit(cache=True, **self.options)(self.py_func)
        finally:
            numba.config.CACHE_DIR = old

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "_dispatcher":
            raise AttributeError(name)
        return getattr(self.dispatcher, name)

    def __repr__(self) -> str:
        return f"<imubench kernel {self.__qualname__}>"


def njit(**options: Any) -> Callable[[Callable], Kernel]:
    """``numba.njit(cache=True, **options)`` with the cache in :func:`kernel_cache_dir` (no cache
    when that directory is not writable, never numba's in-tree ``__pycache__``), created on the
    kernel's first use (:class:`Kernel`)."""
    def decorate(fn: Callable) -> Kernel:
        return Kernel(fn, options)
    return decorate
