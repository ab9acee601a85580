"""Clean-ups of dataset arrays that are recorded, never silent: :func:`drop_duplicate_rows`,
:func:`check_time`, :func:`check_finite`, :func:`reference_quaternions`, :func:`magnetometer_ut`.

Problems they cannot repair raise :class:`~imubench.datasets.base.DatasetFormatError` naming the
file, the field and the row. Units and frames follow :mod:`imubench.core.trial`: seconds, µT,
quaternions ``w, x, y, z`` sensor -> reference.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..core.checks import all_finite, row_sq_norms
from .base import DatasetFormatError

__all__ = ["drop_duplicate_rows", "check_time", "check_finite", "reference_quaternions", "magnetometer_ut"]


def drop_duplicate_rows(t: np.ndarray, columns: dict[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray], int]:
    """Drop rows that repeat the previous row exactly (same timestamp and same values).

    Returns the kept time, columns and the number dropped. A repeated timestamp with different
    values is left for :func:`check_time` to reject: there is no safe way to choose.
    """
    if len(t) < 2:
        return t, columns, 0
    same = np.diff(t) == 0
    for v in columns.values():
        v2 = v.reshape(len(v), -1)
        same &= np.all((v2[1:] == v2[:-1]) | (np.isnan(v2[1:]) & np.isnan(v2[:-1])), axis=1)
    keep = np.r_[True, ~same]
    n_drop = int((~keep).sum())
    if n_drop == 0:
        return t, columns, 0
    return t[keep], {k: v[keep] for k, v in columns.items()}, n_drop


def check_time(path: Path, field: str, t: np.ndarray, row_offset: int = 0) -> None:
    """Timestamps must be finite and strictly increasing; else an error naming the row."""
    if len(t) < 2:
        raise DatasetFormatError(path, field, f"needs at least 2 samples, found {len(t)}")
    bad = ~np.isfinite(t)
    if bad.any():
        raise DatasetFormatError(path, field, f"non-finite timestamp at row {int(np.argmax(bad)) + row_offset}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0)) + 1
        kind = "duplicate timestamp with different data" if dt[k - 1] == 0 else "timestamp goes backwards"
        raise DatasetFormatError(path, field, f"{kind} at row {k + row_offset} "
                                 f"(t={t[k - 1]!r} then {t[k]!r}); {int((dt <= 0).sum())} such rows")


def check_finite(path: Path, field: str, arr: np.ndarray, row_offset: int = 0) -> None:
    """Sensor samples must be finite and present: NaN/inf rows are an error naming the first row
    and count, a zero-length array an error too."""
    if len(arr) == 0:
        raise DatasetFormatError(path, field, "no samples (a zero-length array)")
    if all_finite(arr):
        return
    bad = ~np.all(np.isfinite(arr.reshape(len(arr), -1)), axis=1)
    if bad.any():
        raise DatasetFormatError(path, field, f"{int(bad.sum())} non-finite samples (first at row "
                                 f"{int(np.argmax(bad)) + row_offset}); imubench does not invent sensor data")


def reference_quaternions(path: Path, field: str, q: np.ndarray, *, zero_is_missing: bool = True,
                          norm_tol: float = 0.01, row_offset: int = 0) -> tuple[np.ndarray, dict[str, Any]]:
    """Validate and normalise reference quaternions ``w, x, y, z`` (N, 4).

    All-NaN rows stay NaN (reference missing); all-zero rows become NaN when ``zero_is_missing``
    (a missing reference, never identity); partly-NaN rows and norms off by more than
    ``norm_tol`` are errors. Returns the unit quaternions (sign as given) and a record
    ``{"missing_rows", "zero_rows", "norm_max_dev"}`` for the trial's ``meta``.
    """
    q = np.array(q, dtype=np.float64, copy=True)
    if q.ndim != 2 or q.shape[1] != 4:
        raise DatasetFormatError(path, field, f"expected shape (N, 4), got {q.shape}")
    sq = row_sq_norms(q)                               # |q|² of every row: NaN where a part is NaN
    valid = np.isfinite(sq)
    if not valid.all():
        rest = np.isfinite(q[~valid])
        partial = np.zeros(len(q), bool)
        partial[~valid] = rest.any(axis=1) & ~rest.all(axis=1)
        if partial.any():
            raise DatasetFormatError(path, field, f"{int(partial.sum())} rows are partly NaN "
                                     f"(first at row {int(np.argmax(partial)) + row_offset})")
        valid[~valid] = rest.all(axis=1)               # finite rows whose square overflowed: the norm check fails them
    zero = valid & (sq == 0.0)
    if zero.any():
        zero[zero] = np.all(q[zero] == 0.0, axis=1)    # (a square also underflows to 0 for |q| < 1e-154)
    if zero_is_missing:
        q[zero] = np.nan
        valid &= ~zero
    with np.errstate(over="ignore"):
        row_norm = np.sqrt(sq)
    norms = row_norm[valid]
    dev = float(np.max(np.abs(norms - 1.0))) if len(norms) else 0.0
    if not dev <= norm_tol:
        k = int(np.flatnonzero(valid)[np.argmax(np.abs(norms - 1.0))])
        raise DatasetFormatError(path, field, f"not a unit quaternion: |q| = {np.linalg.norm(q[k]):.6f} at row "
                                 f"{k + row_offset} (tolerance {norm_tol})")
    q /= np.where(valid, row_norm, 1.0)[:, None]       # the other rows are all NaN (or inf) and stay so
    return q, {"missing_rows": int((~valid).sum()), "zero_rows": int(zero.sum()), "norm_max_dev": dev}


def magnetometer_ut(mag: np.ndarray, nominal_field_ut: float) -> tuple[np.ndarray, str]:
    """A magnetometer series in µT, and a note on the unit found.

    Median |mag| in 3–1000 is taken as µT already; in 0.3–3 as arbitrary units normalised to the
    local field (Xsens "a.u.", |mag| ≈ 1) and scaled by ``nominal_field_ut`` (direction exact,
    magnitude nominal). Anything else is left to :class:`~imubench.core.trial.Trial` to reject.
    """
    med = float(np.median(np.linalg.norm(mag, axis=1)))
    if 3.0 <= med <= 1000.0:
        return mag, f"µT (median |mag| {med:.1f})"
    if 0.3 <= med < 3.0:
        return mag * nominal_field_ut, (f"a.u. normalised to the local field (median |mag| {med:.3f}), "
                                        f"× {nominal_field_ut} µT nominal")
    return mag, f"unknown (median |mag| {med:.3g})"
