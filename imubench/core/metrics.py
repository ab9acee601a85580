"""Orientation error metrics (BROAD's definitions, plus the paper's yaw-free variant).

The error quaternion is taken in the earth (reference) frame, ``e = q_est ⊗ q_ref⁻¹``:

- total error ``2·acos|e_w|``
- heading error ``2·atan(|e_z / e_w|)`` (rotation about the vertical)
- inclination error ``2·acos√(e_w² + e_z²)`` (everything but the vertical rotation)

Per-trial values are RMSE in degrees over ``eval_mask`` samples with a valid reference.
``total_aligned`` removes one constant heading offset per trial (the circular mean of the
signed heading error) before taking the total error: the fair total for an estimator that
cannot observe heading. ``total_yawfree`` is the paper's "total rotation error": yaw set to
zero in the ZYX Euler angles of both estimate and reference, then the total error.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import quat as Q
from .checks import all_finite
from .trial import Trial

__all__ = ["Metric", "METRICS", "error_angles", "evaluate", "rmse_deg", "heading_offset", "checked_estimate",
           "not_applicable"]


@dataclass(frozen=True)
class Metric:
    """A named per-trial metric (degrees, lower is better)."""

    name: str
    description: str
    needs_heading: bool   # meaningless for an estimator (or reference) without heading
    unit: str = "deg"
    aggregation: str = "rmse"
    higher_is_better: bool = False


METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("total", "total rotation error, 2·acos|e_w|", needs_heading=True),
    Metric("heading", "heading error, 2·atan|e_z/e_w|", needs_heading=True),
    Metric("inclination", "inclination error, 2·acos√(e_w²+e_z²)", needs_heading=False),
    Metric("total_aligned", "total error after removing one constant heading offset per trial", needs_heading=False),
    Metric("total_yawfree", "paper's total rotation error: ZYX yaw set to 0 on both sides", needs_heading=False),
)}


def error_quat(q_est: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Earth-frame error ``q_est ⊗ q_ref⁻¹`` (N, 4)."""
    return Q.mul(q_est, Q.conj(q_ref))


def error_angles(q_est: np.ndarray, q_ref: np.ndarray) -> dict[str, np.ndarray]:
    """Per-sample total, heading and inclination errors (rad), NaN where either input is NaN."""
    e = error_quat(q_est, q_ref)
    w, x, y, z = np.abs(e[..., 0]), e[..., 1], e[..., 2], e[..., 3]
    # atan2 forms of the same angles: 2·acos|w| = 2·atan2(|v|, |w|) and
    # 2·acos√(w²+z²) = 2·atan2(√(x²+y²), √(w²+z²)); exact near zero, where acos loses digits.
    total = 2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), w)
    head = 2.0 * np.arctan2(np.abs(z), w)
    incl = 2.0 * np.arctan2(np.sqrt(x * x + y * y), np.sqrt(w * w + z * z))
    return {"total": total, "heading": head, "inclination": incl}


def heading_offset(q_est: np.ndarray, q_ref: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Constant heading offset (rad) of the estimate: circular mean of the signed heading error.

    Signed heading error per sample: ``2·atan2(e_z, e_w)`` with ``e_w >= 0``.
    """
    e = error_quat(q_est, q_ref)
    e = e * np.where(e[..., :1] < 0, -1.0, 1.0)
    psi = 2.0 * np.arctan2(e[..., 3], e[..., 0])
    ok = np.isfinite(psi) if mask is None else (np.isfinite(psi) & mask)
    if not np.any(ok):
        return float("nan")
    return float(np.arctan2(np.mean(np.sin(psi[ok])), np.mean(np.cos(psi[ok]))))


def rmse_deg(angles_rad: np.ndarray, mask: np.ndarray) -> float:
    """RMSE in degrees over ``mask``, ignoring NaN samples; NaN if nothing is left."""
    a = angles_rad[mask]
    a = a[np.isfinite(a)]
    if a.size == 0:
        return float("nan")
    return float(np.degrees(np.sqrt(np.mean(a * a))))


def checked_estimate(trial: Trial, q_est: np.ndarray) -> np.ndarray:
    """``q_est`` as contiguous float64 (N, 4); raises ValueError on a wrong shape or any
    non-finite row (a failed estimate is never scored)."""
    q_est = np.ascontiguousarray(q_est, dtype=np.float64)
    if q_est.shape != (trial.n, 4):
        raise ValueError(f"{trial.key}: estimate has shape {q_est.shape}, expected ({trial.n}, 4)")
    if all_finite(q_est):
        return q_est
    bad = ~np.all(np.isfinite(q_est), axis=1)
    if np.any(bad):
        raise ValueError(f"{trial.key}: estimate has {int(bad.sum())} non-finite rows (first at sample "
                         f"{int(np.argmax(bad))}); a failed estimate is never scored")
    return q_est


def not_applicable(trial: Trial, estimates_heading: bool | None = None) -> dict[str, str]:
    """{metric: reason} for the metrics of :data:`METRICS` that mean nothing here: those that
    need heading when the trial's reference has none (``trial.heading_valid`` False) or the
    estimator does not observe it (``estimates_heading`` False: 6D filters, yaw-free networks;
    None: not known, only the trial decides). The tables print these cells as n/a."""
    if not trial.heading_valid:
        why = f"trial {trial.key}: the reference has no meaningful heading"
    elif estimates_heading is False:
        why = "the estimator does not observe heading (6D or yaw-free): its heading is arbitrary"
    else:
        return {}
    return {m.name: why for m in METRICS.values() if m.needs_heading}


def evaluate(trial: Trial, q_est: np.ndarray) -> dict[str, float]:
    """Per-trial metrics (RMSE, degrees) of an estimate (N, 4, sensor -> earth) on ``trial``.

    Returns every metric in :data:`METRICS` plus ``heading_offset_deg`` (the offset removed
    for ``total_aligned``) and ``n_eval`` (samples that counted). Whether a metric is
    meaningful for a given estimator is the report's decision (estimator tags).
    """
    q_est = checked_estimate(trial, q_est)
    q_ref = trial.quat_ref
    mask = trial.eval_mask & np.all(np.isfinite(q_ref), axis=1)
    ang = error_angles(q_est, q_ref)
    out = {k: rmse_deg(v, mask) for k, v in ang.items()}
    offset = heading_offset(q_est, q_ref, mask)
    aligned = Q.mul(Q.from_heading(-offset), q_est) if np.isfinite(offset) else q_est * np.nan
    out["total_aligned"] = rmse_deg(error_angles(aligned, q_ref)["total"], mask)
    yawfree = error_angles(Q.remove_heading(q_est), Q.remove_heading(q_ref))["total"]
    out["total_yawfree"] = rmse_deg(yawfree, mask)
    out["heading_offset_deg"] = float(np.degrees(offset))
    out["n_eval"] = int(mask.sum())
    return out
