"""Compiled per-trial metrics: the definitions of :mod:`imubench.core.metrics` (RMSE in degrees
over the evaluated samples with a finite reference) in one pass, for one estimate (the runner,
:func:`evaluate_fast`) or many at once (grid searches, :func:`grid_metrics`).

``core.metrics.evaluate`` stays the definition; both passes equal it to rounding (tested).
The grid pass walks a grid kernel's (N, 4, P) output with the settings innermost, like the
kernels, so the P settings fill the vector lanes: its angles come from :func:`atan2_pos`
(selects and a polynomial, no libm call, within 2 ulp of ``math.atan2``) instead of libm's
scalar ``atan2``, the earth-frame error is computed once per sample and setting for all the
metrics asked for, and its multiplies and adds may fuse (``fastmath={"contract"}``: FMA where
the CPU has it; nothing else of fast-math). Every setting gets the same bits whatever the grid,
chunk or thread count; they may differ from :func:`evaluate_fast`'s in the last bits (≤ 1e-13
deg, tested).
"""
from __future__ import annotations

import math

import numpy as np

from .jit import njit
from .parallel import LANES, run_chunks

__all__ = ["FAST_METRICS", "grid_metrics", "evaluate_fast", "atan2_pos"]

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
def _yawfree_rows(q, mask, out):  # pragma: no cover - compiled
    """``out[k] = _yawfree(q[k])`` for the samples ``mask`` selects (the others are left as they are)."""
    for k in range(q.shape[0]):
        if mask[k]:
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = _yawfree(q[k, 0], q[k, 1], q[k, 2], q[k, 3])


@njit(fastmath=False)
def _grid_metrics(q_est, q_ref, ref_free, mask, want, out, offsets):  # pragma: no cover - compiled
    """``ref_free``: the yaw-free reference of every masked sample (:func:`_yawfree_rows`), or
    (0, 4) to compute it per sample and setting here; the same bits either way."""
    n = q_ref.shape[0]
    free_given = ref_free.shape[0] > 0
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
                if free_given:
                    b = (ref_free[k, 0], ref_free[k, 1], ref_free[k, 2], ref_free[k, 3])
                else:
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


#: (atan(u)/u − 1)/u² as a polynomial in z = u² on |u| ≤ tan(π/8), lowest degree first (a
#: Chebyshev fit to 40-digit values, degree 10; relative error of the atan < 2e-16)
_ATAN_POLY = (-0.33333333333333326, 0.19999999999994086, -0.14285714284481754, 0.11111111005585772,
              -0.0909090431754569, 0.07692179168372903, -0.06664474627546399, 0.05857954331450998,
              -0.05084928654128961, 0.03922789786600753, -0.019183482806421463)
_A0, _A1, _A2, _A3, _A4, _A5, _A6, _A7, _A8, _A9, _A10 = _ATAN_POLY
TAN_PI_8 = math.tan(math.pi / 8.0)
PI_2 = math.pi / 2.0
PI_4 = math.pi / 4.0


@njit(fastmath={"contract"}, error_model="numpy", inline="always")
def atan2_pos(y, x):  # pragma: no cover - compiled
    """``atan2(y, x)`` in [0, π/2] rad for ``y, x >= 0`` (0 for both 0), without branches or libm
    calls so that a loop over settings vectorises: the smaller over the larger argument, reduced
    to |u| ≤ tan(π/8) by ``atan t = π/4 + atan((t − 1)/(t + 1))``, then :data:`_ATAN_POLY`."""
    swap = y > x
    a = x if swap else y
    b = y if swap else x
    big = a > TAN_PI_8 * b
    num = a - b if big else a
    den = a + b if big else b
    u = num / den
    u = u if den > 0.0 else 0.0
    z = u * u
    poly = ((((((((((_A10 * z + _A9) * z + _A8) * z + _A7) * z + _A6) * z + _A5) * z + _A4) * z + _A3) * z
              + _A2) * z + _A1) * z + _A0)
    r = u + u * (z * poly)
    r = r + PI_4 if big else r
    return PI_2 - r if swap else r


@njit(fastmath={"contract"}, error_model="numpy", inline="always")
def _half_angle_sel(X, Y):  # pragma: no cover - compiled
    """:func:`_half_angle` with selects instead of branches (the same bits)."""
    r = math.sqrt(X * X + Y * Y)
    c1 = math.sqrt(0.5 * (r + X) / r)
    s1 = 0.5 * Y / (r * c1)
    s2 = math.sqrt(0.5 * (r - X) / r)
    s2 = -s2 if Y < 0.0 else s2
    c2 = 0.5 * Y / (r * s2)
    c = c1 if X >= 0.0 else c2
    s = s1 if X >= 0.0 else s2
    return (1.0 if r == 0.0 else c), (0.0 if r == 0.0 else s)


@njit(fastmath={"contract"}, error_model="numpy", inline="always")
def _yawfree_sel(w, x, y, z):  # pragma: no cover - compiled
    """:func:`_yawfree` with selects instead of branches (the same bits)."""
    c, s = _half_angle_sel(1.0 - 2.0 * (y * y + z * z), 2.0 * (w * z + x * y))
    return (c * w + s * z, c * x + s * y, c * y - s * x, c * z - s * w)


#: :func:`_err` for the grid pass, where mul-adds may fuse (FMA; ``fastmath={"contract"}``, as
#: every function of that pass): its sums differ from the unfused ones in the last bits only
_err_c = njit(fastmath={"contract"}, error_model="numpy", inline="always")(_err.py_func)


@njit(fastmath={"contract"}, error_model="numpy", inline="always")
def _total_pos(w, x, y, z):  # pragma: no cover - compiled
    return 2.0 * atan2_pos(math.sqrt(x * x + y * y + z * z), abs(w))


@njit(fastmath={"contract"}, error_model="numpy", inline="always")
def _row(q, k, lo, m, mp, qw, qx, qy, qz):  # pragma: no cover - compiled
    """Sample ``k`` of the settings ``lo:lo+m`` of ``q`` (N, 4, P) into the lane buffers
    (length ``mp``), the pad lanes repeating the last setting."""
    for p in range(m):
        qw[p] = q[k, 0, lo + p]
        qx[p] = q[k, 1, lo + p]
        qy[p] = q[k, 2, lo + p]
        qz[p] = q[k, 3, lo + p]
    for p in range(m, mp):
        qw[p] = qw[m - 1]
        qx[p] = qx[m - 1]
        qy[p] = qy[m - 1]
        qz[p] = qz[m - 1]


@njit(fastmath={"contract"}, error_model="numpy", nogil=True)
def _grid_metrics_soa(q, q_ref, mask, want, out, offsets, lo, hi):  # pragma: no cover - compiled
    """The metrics of the settings ``lo:hi`` of ``q`` (N, 4, P), settings innermost, into
    ``out[lo:hi]`` (P, 5) deg and ``offsets[lo:hi]`` rad (see :func:`grid_metrics`); ``q_ref``
    is zero where ``mask`` is False. Releases the GIL: threads may run disjoint ``lo:hi``."""
    n = q.shape[0]
    m = hi - lo
    mp = -(-m // LANES) * LANES  # lanes padded to whole vectors (the pad repeats the last setting)
    w_tot, w_head, w_incl, w_al, w_free = want[0], want[1], want[2], want[3], want[4]
    fin = np.zeros(mp)
    s_tot = np.zeros(mp)
    s_head = np.zeros(mp)
    s_incl = np.zeros(mp)
    s_sin = np.zeros(mp)
    s_cos = np.zeros(mp)
    s_free = np.zeros(mp)
    s_al = np.zeros(mp)
    qw = np.empty(mp)
    qx = np.empty(mp)
    qy = np.empty(mp)
    qz = np.empty(mp)
    ew = np.empty(mp)
    ex = np.empty(mp)
    ey = np.empty(mp)
    ez = np.empty(mp)
    cnt = 0
    for k in range(n):
        _row(q, k, lo, m, mp, qw, qx, qy, qz)
        for p in range(mp):  # x − x is 0 for a finite x, NaN otherwise
            fin[p] += (qw[p] - qw[p]) + (qx[p] - qx[p]) + (qy[p] - qy[p]) + (qz[p] - qz[p])
        if not mask[k]:
            continue
        cnt += 1
        rw, rx, ry, rz = q_ref[k, 0], q_ref[k, 1], q_ref[k, 2], q_ref[k, 3]
        for p in range(mp):  # the earth-frame error, once for every metric below
            ew[p], ex[p], ey[p], ez[p] = _err_c(qw[p], qx[p], qy[p], qz[p], rw, rx, ry, rz)
        if w_tot:
            for p in range(mp):
                t = _total_pos(ew[p], ex[p], ey[p], ez[p])
                s_tot[p] += t * t
        if w_head:
            for p in range(mp):
                h = 2.0 * atan2_pos(abs(ez[p]), abs(ew[p]))
                s_head[p] += h * h
        if w_incl:
            for p in range(mp):
                i = 2.0 * atan2_pos(math.sqrt(ex[p] * ex[p] + ey[p] * ey[p]), math.sqrt(ew[p] * ew[p] + ez[p] * ez[p]))
                s_incl[p] += i * i
        if w_al:
            # signed heading error ψ = 2·atan2(e_z, e_w) (e_w >= 0): sin ψ, cos ψ from the half angle
            for p in range(mp):
                r2 = ew[p] * ew[p] + ez[p] * ez[p]
                sn = 2.0 * ew[p] * ez[p] / r2
                cs = (ew[p] * ew[p] - ez[p] * ez[p]) / r2
                s_sin[p] += sn if r2 > 0.0 else 0.0
                s_cos[p] += cs if r2 > 0.0 else 1.0
        if w_free:
            bw, bx, by, bz = _yawfree(rw, rx, ry, rz)
            for p in range(mp):
                aw, ax, ay, az = _yawfree_sel(qw[p], qx[p], qy[p], qz[p])
                fw, fx, fy, fz = _err_c(aw, ax, ay, az, bw, bx, by, bz)
                f = _total_pos(fw, fx, fy, fz)
                s_free[p] += f * f
    ok = np.empty(mp, np.bool_)
    for p in range(mp):
        ok[p] = fin[p] == 0.0 and cnt > 0
    if w_al:
        # total after removing the constant heading offset (circular mean of ψ): (c, 0, 0, −s) ⊗ e
        ca = np.empty(mp)
        sa = np.empty(mp)
        for p in range(mp):
            ca[p], sa[p] = _half_angle(s_cos[p] / cnt, s_sin[p] / cnt) if ok[p] else (1.0, 0.0)
        for k in range(n):
            if not mask[k]:
                continue
            _row(q, k, lo, m, mp, qw, qx, qy, qz)
            rw, rx, ry, rz = q_ref[k, 0], q_ref[k, 1], q_ref[k, 2], q_ref[k, 3]
            for p in range(mp):
                ew, ex, ey, ez = _err_c(qw[p], qx[p], qy[p], qz[p], rw, rx, ry, rz)
                c, s = ca[p], sa[p]
                t = _total_pos(c * ew + s * ez, c * ex + s * ey, c * ey - s * ex, c * ez - s * ew)
                s_al[p] += t * t
    r2d = 180.0 / math.pi
    for p in range(m):
        offsets[lo + p] = math.atan2(s_sin[p], s_cos[p]) if ok[p] and w_al else np.nan
        sums = (s_tot[p], s_head[p], s_incl[p], s_al[p], s_free[p])
        for j in range(5):
            out[lo + p, j] = r2d * math.sqrt(sums[j] / cnt) if ok[p] and want[j] else np.nan


def grid_metrics(q_est: np.ndarray, q_ref: np.ndarray, eval_mask: np.ndarray,
                 metrics: tuple[str, ...] = FAST_METRICS, threads: int | None = None) -> np.ndarray:
    """RMSE (deg) of estimates (P, N, 4) against a reference (N, 4): (P, 5) in the order of
    :data:`FAST_METRICS`, NaN in the columns not asked for in ``metrics``. Samples count where
    ``eval_mask`` and the reference is finite; a setting with any non-finite estimate row gets
    NaN everywhere (``evaluate`` would refuse it). Estimates that are a (P, N, 4) view of an
    (N, 4, P) array (``estimate_grid`` of the lock-step kernels) are read in place; others are
    copied to that layout. ``threads``: default :func:`~imubench.core.parallel.grid_threads`."""
    unknown = set(metrics) - set(FAST_METRICS)
    if unknown:
        raise ValueError(f"no compiled metric {sorted(unknown)}; available: {', '.join(FAST_METRICS)}")
    if np.ndim(q_est) == 2:
        q_est = np.asarray(q_est)[None]
    q_ref = np.ascontiguousarray(q_ref, dtype=np.float64)
    mask = np.ascontiguousarray(np.asarray(eval_mask, bool) & np.all(np.isfinite(q_ref), axis=1))
    want = np.array([m in metrics for m in FAST_METRICS])
    n_set = q_est.shape[0]
    out = np.empty((n_set, len(FAST_METRICS)))
    offsets = np.empty(n_set)
    soa = np.asarray(q_est).transpose(1, 2, 0)
    if not (soa.flags.c_contiguous and soa.dtype == np.float64):
        soa = np.ascontiguousarray(soa, dtype=np.float64)
    ref = np.where(mask[:, None], q_ref, 0.0)
    run_chunks(lambda lo, hi: _grid_metrics_soa(soa, ref, mask, want, out, offsets, lo, hi), n_set, LANES, threads)
    return out


#: the reference side of the trial scored last: (quat_ref, eval_mask, mask, masked reference,
#: yaw-free reference). The runner scores a trial's estimators one after another, and a Trial's
#: arrays are read-only copies, so the same arrays mean the same values.
_LAST_REFERENCE: list[tuple | None] = [None]


def _reference(trial) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The evaluated samples (``eval_mask`` and a finite reference), the reference with the
    others zeroed, and its yaw-free form: computed once per trial, not once per estimator."""
    last = _LAST_REFERENCE[0]
    if last is not None and last[0] is trial.quat_ref and last[1] is trial.eval_mask:
        return last[2], last[3], last[4]
    q_ref = trial.quat_ref
    mask = np.ascontiguousarray(trial.eval_mask & np.all(np.isfinite(q_ref), axis=1))
    ref = np.where(mask[:, None], q_ref, 0.0)
    ref_free = np.zeros_like(ref)
    _yawfree_rows(ref, mask, ref_free)
    if not (trial.quat_ref.flags.writeable or trial.eval_mask.flags.writeable):
        _LAST_REFERENCE[0] = (trial.quat_ref, trial.eval_mask, mask, ref, ref_free)
    return mask, ref, ref_free


def evaluate_fast(trial, q_est: np.ndarray) -> dict[str, float]:
    """:func:`imubench.core.metrics.evaluate` in one compiled pass (same keys, equal to rounding).

    What the runner scores with; ``evaluate`` stays the readable definition (parity-tested).
    """
    from .metrics import checked_estimate

    q_est = checked_estimate(trial, q_est)
    mask, ref, ref_free = _reference(trial)
    out = np.empty((1, len(FAST_METRICS)))
    offsets = np.empty(1)
    _grid_metrics(q_est[None], ref, ref_free, mask, np.ones(len(FAST_METRICS), bool), out, offsets)
    res = {m: float(out[0, j]) for j, m in enumerate(FAST_METRICS)}
    res["heading_offset_deg"] = float(np.degrees(offsets[0]))
    res["n_eval"] = int(mask.sum())
    return res
