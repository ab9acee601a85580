"""Compiled per-trial metrics: the definitions of :mod:`imubench.core.metrics` (RMSE in degrees
over the evaluated samples with a finite reference) in one pass, for one estimate (the runner)
or many at once (grid searches).

``core.metrics.evaluate`` stays the definition; :func:`grid_metrics` equals it to rounding
(tested) and is what makes a 30-setting grid over 1.3 M samples take seconds.
"""
from __future__ import annotations

import math

import numpy as np

from .jit import njit

__all__ = ["FAST_METRICS", "grid_metrics", "evaluate_fast"]

#: metric names in the order of :func:`grid_metrics`' columns
FAST_METRICS = ("total", "heading", "inclination", "total_aligned", "total_yawfree")


@njit(fastmath=False)
def _err(aw, ax, ay, az, bw, bx, by, bz):  # pragma: no cover - compiled
    """e = a ⊗ b* (earth-frame error of estimate a w.r.t. reference b)."""
    bx, by, bz = -bx, -by, -bz
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


@njit(fastmath=False)
def _total(w, x, y, z):  # pragma: no cover - compiled
    return 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))


@njit(fastmath=False)
def _half_angle(X, Y):  # pragma: no cover - compiled
    """(cos(θ/2), sin(θ/2)) of θ = atan2(Y, X), algebraically (no trigonometric calls)."""
    r = math.sqrt(X * X + Y * Y)
    if r == 0.0:
        return 1.0, 0.0
    if X >= 0.0:
        c = math.sqrt(0.5 * (r + X) / r)
        return c, 0.5 * Y / (r * c)
    sn = math.sqrt(0.5 * (r - X) / r)
    if Y < 0.0:
        sn = -sn
    return 0.5 * Y / (r * sn), sn


@njit(fastmath=False)
def _yawfree(w, x, y, z):  # pragma: no cover - compiled
    """Rz(−yaw) ⊗ q with the ZYX yaw of q (``core.quat.remove_heading``)."""
    c, s = _half_angle(1.0 - 2.0 * (y * y + z * z), 2.0 * (w * z + x * y))
    return (c * w + s * z, c * x + s * y, c * y - s * x, c * z - s * w)


@njit(fastmath=False)
def _grid_metrics(q_est, q_ref, mask, want, out, offsets):  # pragma: no cover - compiled
    n = q_ref.shape[0]
    for p in range(q_est.shape[0]):
        finite = True
        for k in range(n):
            for c in range(4):
                if not math.isfinite(q_est[p, k, c]):
                    finite = False
        offsets[p] = np.nan
        if not finite:
            for j in range(5):
                out[p, j] = np.nan
            continue
        s_tot = 0.0
        s_head = 0.0
        s_incl = 0.0
        s_free = 0.0
        s_sin = 0.0
        s_cos = 0.0
        cnt = 0
        for k in range(n):
            if not mask[k]:
                continue
            ew, ex, ey, ez = _err(q_est[p, k, 0], q_est[p, k, 1], q_est[p, k, 2], q_est[p, k, 3],
                                  q_ref[k, 0], q_ref[k, 1], q_ref[k, 2], q_ref[k, 3])
            if want[0]:
                t = _total(ew, ex, ey, ez)
                s_tot += t * t
            if want[1]:
                h = 2.0 * math.atan2(abs(ez), abs(ew))
                s_head += h * h
            if want[2]:
                i = 2.0 * math.atan2(math.sqrt(ex * ex + ey * ey), math.sqrt(ew * ew + ez * ez))
                s_incl += i * i
            if want[3]:
                # signed heading error ψ = 2·atan2(e_z, e_w) (e_w >= 0): sin ψ, cos ψ from the half angle
                r2 = ew * ew + ez * ez
                if r2 > 0.0:
                    s_sin += 2.0 * ew * ez / r2
                    s_cos += (ew * ew - ez * ez) / r2
                else:
                    s_cos += 1.0
            if want[4]:
                a = _yawfree(q_est[p, k, 0], q_est[p, k, 1], q_est[p, k, 2], q_est[p, k, 3])
                b = _yawfree(q_ref[k, 0], q_ref[k, 1], q_ref[k, 2], q_ref[k, 3])
                fw, fx, fy, fz = _err(a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3])
                f = _total(fw, fx, fy, fz)
                s_free += f * f
            cnt += 1
        if cnt == 0:
            for j in range(5):
                out[p, j] = np.nan
            continue
        s_al = 0.0
        if want[3]:
            # total after removing the constant heading offset (circular mean of ψ): (c, 0, 0, −s) ⊗ e
            c, s = _half_angle(s_cos / cnt, s_sin / cnt)
            offsets[p] = math.atan2(s_sin, s_cos)
            for k in range(n):
                if not mask[k]:
                    continue
                ew, ex, ey, ez = _err(q_est[p, k, 0], q_est[p, k, 1], q_est[p, k, 2], q_est[p, k, 3],
                                      q_ref[k, 0], q_ref[k, 1], q_ref[k, 2], q_ref[k, 3])
                t = _total(c * ew + s * ez, c * ex + s * ey, c * ey - s * ex, c * ez - s * ew)
                s_al += t * t
        r2d = 180.0 / math.pi
        sums = (s_tot, s_head, s_incl, s_al, s_free)
        for j in range(5):
            out[p, j] = r2d * math.sqrt(sums[j] / cnt) if want[j] else np.nan


@njit()
def _settings_outermost(soa, out):  # pragma: no cover - compiled
    """``out[p, k, c] = soa[k, c, p]``: (N, 4, P) -> (P, N, 4), reading the source in order
    (P sequential write streams); numpy's copy of the transposed view walks the source with
    a stride of 4P and is ~6x slower."""
    for k in range(soa.shape[0]):
        for c in range(4):
            for p in range(soa.shape[2]):
                out[p, k, c] = soa[k, c, p]


def grid_metrics(q_est: np.ndarray, q_ref: np.ndarray, eval_mask: np.ndarray,
                 metrics: tuple[str, ...] = FAST_METRICS) -> np.ndarray:
    """RMSE (deg) of estimates (P, N, 4) against a reference (N, 4): (P, 5) in the order of
    :data:`FAST_METRICS`, NaN in the columns not asked for in ``metrics``. Samples count where
    ``eval_mask`` and the reference is finite; a setting with any non-finite estimate row gets
    NaN everywhere (``evaluate`` would refuse it). Estimates that are a (P, N, 4) view of an
    (N, 4, P) array (``estimate_grid`` of the lock-step kernels) are reordered by a compiled copy."""
    unknown = set(metrics) - set(FAST_METRICS)
    if unknown:
        raise ValueError(f"no compiled metric {sorted(unknown)}; available: {', '.join(FAST_METRICS)}")
    if np.ndim(q_est) == 2:
        q_est = np.asarray(q_est)[None]
    q_ref = np.ascontiguousarray(q_ref, dtype=np.float64)
    mask = np.ascontiguousarray(np.asarray(eval_mask, bool) & np.all(np.isfinite(q_ref), axis=1))
    want = np.array([m in metrics for m in FAST_METRICS])
    out = np.empty((q_est.shape[0], len(FAST_METRICS)))
    offsets = np.empty(q_est.shape[0])
    soa = np.asarray(q_est).transpose(1, 2, 0)
    if q_est.shape[0] > 1 and soa.flags.c_contiguous and soa.dtype == np.float64:
        # a grid kernel's (N, 4, P) output seen as (P, N, 4): one pass per setting needs its
        # samples contiguous; the compiled copy is a small fraction of the pass
        q_est = np.empty(q_est.shape)
        _settings_outermost(soa, q_est)
    q_est = np.ascontiguousarray(q_est, dtype=np.float64)
    _grid_metrics(q_est, np.where(mask[:, None], q_ref, 0.0), mask, want, out, offsets)
    return out


def evaluate_fast(trial, q_est: np.ndarray) -> dict[str, float]:
    """:func:`imubench.core.metrics.evaluate` in one compiled pass (same keys, equal to rounding).

    What the runner scores with; ``evaluate`` stays the readable definition (parity-tested).
    """
    from .metrics import checked_estimate

    q_est = checked_estimate(trial, q_est)
    q_ref = trial.quat_ref
    mask = np.ascontiguousarray(trial.eval_mask & np.all(np.isfinite(q_ref), axis=1))
    out = np.empty((1, len(FAST_METRICS)))
    offsets = np.empty(1)
    _grid_metrics(q_est[None], np.where(mask[:, None], q_ref, 0.0), mask, np.ones(len(FAST_METRICS), bool),
                  out, offsets)
    res = {m: float(out[0, j]) for j, m in enumerate(FAST_METRICS)}
    res["heading_offset_deg"] = float(np.degrees(offsets[0]))
    res["n_eval"] = int(mask.sum())
    return res
