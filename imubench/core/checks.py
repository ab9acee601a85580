"""Value checks on sample arrays that cost one pass over data that is fine (loading validates
every trial; the detailed, slower search for the offending row runs only after a check fails)."""
from __future__ import annotations

import numpy as np

__all__ = ["all_finite", "row_norms", "row_sq_norms"]


def all_finite(a: np.ndarray) -> bool:
    """Every element finite. The sum is finite iff every element is (NaN and ±inf propagate), up
    to overflow of huge finite values, which reads as "not all finite": callers then look for the
    non-finite rows and find none. No temporary array."""
    with np.errstate(over="ignore", invalid="ignore"):
        return bool(np.isfinite(np.add.reduce(a, axis=None)))


def row_sq_norms(a: np.ndarray) -> np.ndarray:
    """Squared Euclidean norm of every row of a 2-D array, summed left to right like
    ``np.add.reduce(a * a, axis=1)`` (bit for bit: no SIMD reassociation, whatever the alignment),
    without its (N, k) temporary; NaN in a row with a NaN."""
    with np.errstate(over="ignore", invalid="ignore"):
        sq = a[:, 0] * a[:, 0]
        for j in range(1, a.shape[1]):
            sq += a[:, j] * a[:, j]
    return sq


def row_norms(a: np.ndarray) -> np.ndarray:
    """Euclidean norm of every row of a 2-D array (bit for bit ``np.linalg.norm(a, axis=1)``)."""
    return np.sqrt(row_sq_norms(a))
