"""Allocator settings for CPU training (speed only: the numbers computed do not change).

A training step of a window network allocates and frees tens of MB of activations and gradients.
glibc serves blocks above its mmap threshold (128 KiB, growing dynamically to at most 32 MiB) with
fresh ``mmap`` calls and returns freed heap tops above 128 KiB to the kernel, so every step
touches new pages: about 45 000 minor page faults per Model C step at the shipped widths
(batch 500). :func:`tune_malloc` raises both thresholds so freed memory stays in the process and
is reused; measured in ``benchmarks/bench_training.py``.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["tune_malloc", "MALLOC_KEEP_BYTES"]

#: mmap and trim threshold set by :func:`tune_malloc` (bytes): blocks below it come from the heap,
#: and a free heap top below it is kept.
MALLOC_KEEP_BYTES = 1 << 30

_M_TRIM_THRESHOLD = -1   # glibc <malloc.h>
_M_MMAP_THRESHOLD = -3


def tune_malloc(keep_bytes: int = MALLOC_KEEP_BYTES) -> bool:
    """Set glibc's mmap and trim thresholds to ``keep_bytes``; True if applied, False where the C
    library is not glibc (macOS, Windows, musl) or refuses the values."""
    if not sys.platform.startswith("linux"):
        return False
    name = ctypes.util.find_library("c") or "libc.so.6"
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, int(keep_bytes))) and bool(mallopt(_M_TRIM_THRESHOLD, int(keep_bytes)))
