"""Aligning a reference to the IMU it is meant to describe, and checking that it does.

Optical references describe a marker body in a lab frame; the IMU is a different body frame
(mounting misalignment), and the lab frame need not be level. Two constant rotations fix that:

- body alignment ``b`` (IMU -> reference body), from angular rates: the reference's body rate
  ``ω_ref(k+½) = 2·log(q_k* ⊗ q_{k+1}) / Δt`` must equal ``R(b)·ω_gyr``; ``R`` minimises
  ``Σ |ω_ref − R ω_gyr|²`` (Kabsch/Wahba, SVD). Then ``q_imu = q_ref ⊗ b``.
- levelling ``a`` (reference frame -> a z-up frame, heading kept arbitrary), from gravity: the
  mean direction of the specific force in the reference frame, ``q ⊗ acc ⊗ q*``, over
  near-static samples is "up"; ``a`` rotates it onto +z. Then ``q_level = a ⊗ q``.

Both use sensor data of the trial itself, so they are applied only where a dataset needs them
(documented per dataset in docs/datasets.md) and every estimate is recorded in the trial's
``meta``. :func:`consistency` is the diagnostic that tells whether a reference agrees with the
gyroscope and accelerometer at all (used by adapters' meta and ``imubench datasets verify``).
:func:`slerp_resample` puts a reference sampled on its own clock onto the IMU time base.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..core import quat as Q
from ..core.constants import NOMINAL_GRAVITY

__all__ = ["reference_rate", "kabsch", "gyro_attitude", "reference_outliers", "estimate_body_alignment",
           "estimate_level", "consistency", "slerp_resample"]


def reference_rate(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Body-frame angular rate (N-1, 3), rad/s, between consecutive reference samples.

    ``q`` sensor -> reference (N, 4); NaN where either sample is missing.
    """
    d = Q.mul(Q.conj(q[:-1]), q[1:])
    d = d * np.where(d[:, :1] < 0, -1.0, 1.0)
    axis, angle = Q.to_axis_angle(d)
    with np.errstate(invalid="ignore", divide="ignore"):
        return axis * (angle / np.diff(t))[:, None]


def kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrix ``R`` minimising ``Σ |b_i − R a_i|²`` over rows of (M, 3) arrays."""
    h = a.T @ b
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def _rate_pairs(t, gyr, q, max_rate, clip_level, span=1):
    """Reference and gyroscope rates over ``span`` sample intervals (rad/s, each in its own frame).

    ``span`` = 1: the reference rate between neighbours and the mean of the two gyro samples;
    ``span`` > 1: both as rotation vectors over the span divided by its duration (the gyroscope
    integrated with midpoint rates), which averages the reference's sample-to-sample noise.
    """
    if span == 1:
        w_ref = reference_rate(t, q)
        g_mid = 0.5 * (gyr[1:] + gyr[:-1])
        dt = np.diff(t)
    else:
        dt = t[span:] - t[:-span]
        w_ref = _log_rate(Q.mul(Q.conj(q[:-span]), q[span:]), dt)
        g = gyro_attitude(t, gyr)
        g_mid = _log_rate(Q.mul(Q.conj(g[:-span]), g[span:]), dt)
    ok = np.all(np.isfinite(w_ref), axis=1)
    # |ω|·Δt near π aliases (the sampled rotation wraps); saturated gyro samples lie
    ok &= np.linalg.norm(w_ref, axis=1) * dt < 0.5
    ok &= np.linalg.norm(w_ref, axis=1) < max_rate
    if clip_level is not None:
        sat = np.any(np.abs(gyr) >= clip_level, axis=1)
        hit = np.convolve(sat.astype(float), np.ones(span + 1), mode="valid") > 0
        ok &= ~hit
    return w_ref, g_mid, ok


def _log_rate(d: np.ndarray, dt: np.ndarray) -> np.ndarray:
    d = d * np.where(d[:, :1] < 0, -1.0, 1.0)
    axis, angle = Q.to_axis_angle(d)
    with np.errstate(invalid="ignore", divide="ignore"):
        return axis * (angle / dt)[:, None]


def gyro_attitude(t: np.ndarray, gyr: np.ndarray) -> np.ndarray:
    """Strapdown attitude (N, 4) from midpoint rates: sensor at sample k -> sensor at sample 0.

    ``G[i]* ⊗ G[j]`` is the rotation the gyroscope (rad/s, N×3) measured from sample i to j.
    """
    steps = np.empty((len(t), 4))
    steps[0] = Q.identity()
    steps[1:] = Q.exp_rotvec(0.5 * (gyr[1:] + gyr[:-1]) * np.diff(t)[:, None])
    return Q.scan_mul(steps)


def _angle(d: np.ndarray) -> np.ndarray:
    return 2.0 * np.arccos(np.clip(np.abs(d[..., 0]), 0.0, 1.0))


def reference_outliers(t: np.ndarray, gyr: np.ndarray, q: np.ndarray, *, jump_deg: float = 5.0,
                       max_run: int = 50) -> tuple[np.ndarray, dict[str, Any]]:
    """Reference samples that jump away from the motion the gyroscope shows, and a record.

    ``t`` s, ``gyr`` rad/s (N, 3) IMU frame, ``q`` (N, 4) reference body -> reference (NaN rows
    missing). The comparison uses rotation *angles* only, so it needs no IMU-to-reference
    alignment: between reference samples i and j the reference turns by ``angle(q_i* ⊗ q_j)``,
    the gyroscope by ``angle(G_i* ⊗ G_j)`` (:func:`gyro_attitude`). Walking along the valid
    samples from an anchor, a step whose two angles differ by more than ``jump_deg`` starts a
    jump; the first later sample within ``max_run`` samples that agrees with the anchor again
    ends it, and the samples in between are outliers. A jump that never returns (a persistent
    change of the reference, e.g. a redefined marker body) is counted as unresolved and accepted.
    Returns ``(mask, record)``: mask True at outliers; record ``{"jump_deg", "outlier_samples",
    "jumps", "unresolved_jumps", "largest_jump_deg"}``.
    """
    n = len(t)
    out = np.zeros(n, bool)
    rec: dict[str, Any] = {"jump_deg": jump_deg, "outlier_samples": 0, "jumps": 0, "unresolved_jumps": 0,
                           "largest_jump_deg": 0.0}
    idx = np.flatnonzero(np.all(np.isfinite(q), axis=1))
    if len(idx) < 3:
        return out, rec
    g = gyro_attitude(t, gyr)
    tol = np.radians(jump_deg)

    def mismatch(i: int, js: np.ndarray) -> np.ndarray:
        ref = _angle(Q.mul(Q.conj(q[i])[None], q[js]))
        imu = _angle(Q.mul(Q.conj(g[i])[None], g[js]))
        return np.abs(ref - imu)

    step_bad = np.abs(_angle(Q.mul(Q.conj(q[idx[:-1]]), q[idx[1:]]))
                      - _angle(Q.mul(Q.conj(g[idx[:-1]]), g[idx[1:]]))) > tol
    bad_pos = np.flatnonzero(step_bad)          # position p: the step idx[p] -> idx[p + 1] jumps
    a = 0                                       # anchor position in idx
    while True:
        nxt = bad_pos[np.searchsorted(bad_pos, a):]
        if not len(nxt):
            break
        a = int(nxt[0])                         # steps before it agree: the anchor moves up to here
        ahead = np.flatnonzero((idx > idx[a]) & (idx <= idx[a] + max_run))
        if len(ahead) < 2:
            break
        m = mismatch(int(idx[a]), idx[ahead])
        rec["largest_jump_deg"] = max(rec["largest_jump_deg"], float(np.degrees(m[0])))
        back = np.flatnonzero(m[1:] <= tol)
        if len(back):
            end = int(ahead[back[0] + 1])
            out[idx[a + 1:end]] = True
            rec["jumps"] += 1
            a = end
        else:
            rec["unresolved_jumps"] += 1
            a += 1
    rec["outlier_samples"] = int(out.sum())
    rec["largest_jump_deg"] = round(rec["largest_jump_deg"], 2)
    return out, rec


def estimate_body_alignment(t: np.ndarray, gyr: np.ndarray, q: np.ndarray, *, max_rate: float = 20.0,
                            clip_level: float | None = None, min_pairs: int = 200,
                            min_excitation: float = 0.05, span: int = 1, robust: bool = False,
                            max_lag: int = 0) -> tuple[np.ndarray | None, dict[str, Any]]:
    """Constant rotation ``b`` (unit quaternion, IMU -> reference body) from rates, and a record.

    ``t`` s (N,), ``gyr`` rad/s (N, 3) IMU frame, ``q`` (N, 4) reference body -> reference.
    Returns ``(None, record)`` when the motion does not determine the rotation: fewer than
    ``min_pairs`` usable sample pairs, or rotation about essentially one axis (the second
    singular value of the rate matrix below ``min_excitation`` times the first). A sub-sample
    time offset between gyroscope and reference (``time_offset_s``, within ±1 period) is fitted
    jointly and recorded, not applied. The record holds the rotation angle and rotation vector
    (deg), the tilt of the IMU's z axis in the reference body (deg) and the RMS rate residual
    before/after (rad/s).

    ``span``: rates over this many sample intervals (1: neighbouring samples); ``robust``:
    Huber-weighted least squares (iteratively reweighted, threshold 1.345 × the residuals'
    robust scale), so that the few pairs a reference glitch spoils do not pull the estimate;
    ``max_lag``: first search whole-sample lags of the gyroscope against the reference within
    ±``max_lag`` samples (least RMS residual). ``time_offset_s`` = δ with
    ``ω_ref(t) ≈ R·ω_gyr(t + δ)``, whole lag and sub-sample part together.
    """
    w_ref, g_mid, ok = _rate_pairs(t, gyr, q, max_rate, clip_level, span)
    lag = _best_lag(w_ref, g_mid, ok, max_lag) if max_lag else 0
    if lag:                                     # pair k: reference at k, gyroscope at k − lag
        g_mid = np.roll(g_mid, lag, axis=0)
        ok = ok & np.roll(ok, lag)
        ok[:max(lag, 0)] = False
        ok[len(ok) + min(lag, 0):] = False
    rec: dict[str, Any] = {"pairs": int(ok.sum()), "span": span, "loss": "huber" if robust else "l2"}
    if ok.sum() < min_pairs:
        rec["skipped"] = f"only {int(ok.sum())} usable rate pairs (need {min_pairs})"
        return None, rec
    a, b = g_mid[ok], w_ref[ok]
    s = np.linalg.svd(a, compute_uv=False)
    rec["excitation"] = float(s[1] / s[0]) if s[0] > 0 else 0.0
    rec["rms_before_rad_s"] = float(np.sqrt(np.mean(np.sum((b - a) ** 2, axis=1))))
    if s[0] == 0 or s[1] / s[0] < min_excitation:
        rec["skipped"] = (f"rotation about one axis only (excitation {rec['excitation']:.3f} < {min_excitation}): "
                          "the alignment is not determined")
        return None, rec
    # Fit a sub-sample time offset with the rotation: whether a gyro sample is the rate at its
    # timestamp or the mean over the preceding interval shifts it by half a sample, which at
    # 100 Hz would tilt the estimate by tenths of a degree. g(τ) ≈ g_mid + τ·ġ, |τ| ≤ one period.
    t_pair = 0.5 * (t[span:] + t[:-span])
    gdot = np.gradient(g_mid, t_pair, axis=0)[ok]
    gdot[~np.isfinite(gdot)] = 0.0
    period = float(np.median(np.diff(t)))
    w = np.ones(len(a))
    tau = 0.0
    for _ in range(30 if robust else 1):
        for _ in range(8):
            R = kabsch((a + tau * gdot) * w[:, None], b)
            rg = gdot @ R.T
            den = float(np.sum(w * np.sum(rg * rg, axis=1)))
            res = b - a @ R.T
            tau_new = float(np.clip(np.sum(w * np.sum(res * rg, axis=1)) / den, -period, period)) if den > 0 else 0.0
            done = abs(tau_new - tau) < 1e-4 * period
            tau = tau_new
            if done:
                break
        R = kabsch((a + tau * gdot) * w[:, None], b)
        r = np.linalg.norm(b - (a + tau * gdot) @ R.T, axis=1)
        if not robust:
            break
        scale = 1.4826 * float(np.median(r))
        w_new = np.minimum(1.0, 1.345 * scale / np.maximum(r, 1e-12))
        if np.max(np.abs(w_new - w)) < 1e-3:
            break
        w = w_new
    qb = Q.from_matrix(R)
    axis, angle = Q.to_axis_angle(qb)
    rec["time_offset_s"] = tau - lag * period
    if max_lag:
        rec["lag_samples"] = lag
    rec["rms_after_rad_s"] = float(np.sqrt(np.mean(r ** 2)))
    rec["median_residual_rad_s"] = float(np.median(r))
    rec["angle_deg"] = float(np.degrees(angle))
    rec["rotvec_deg"] = [float(v) for v in np.degrees(axis * angle)]
    rec["about_z_deg"] = float(np.degrees(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1])))
    rec["tilt_deg"] = float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))
    rec["quat_wxyz"] = [float(v) for v in qb]
    return qb, rec


def _best_lag(w_ref: np.ndarray, g_mid: np.ndarray, ok: np.ndarray, max_lag: int) -> int:
    """Whole-sample lag L (|L| ≤ max_lag) for which reference rate k best matches gyro rate k − L."""
    best, best_rms = 0, np.inf
    n = len(ok)
    for lag in range(-max_lag, max_lag + 1):
        k = np.arange(max(lag, 0), n + min(lag, 0))
        use = k[ok[k] & ok[k - lag]]
        if len(use) < 10:
            continue
        a, b = g_mid[use - lag], w_ref[use]
        rms = float(np.sqrt(np.mean(np.sum((b - a @ kabsch(a, b).T) ** 2, axis=1))))
        if rms < best_rms:
            best, best_rms = lag, rms
    return best


def _static_mask(acc: np.ndarray, gyr: np.ndarray, acc_tol: float = 0.3, gyr_tol: float = 0.2) -> np.ndarray:
    return (np.abs(np.linalg.norm(acc, axis=1) - NOMINAL_GRAVITY) < acc_tol) & (np.linalg.norm(gyr, axis=1) < gyr_tol)


def estimate_level(q: np.ndarray, acc: np.ndarray, gyr: np.ndarray, *, min_static: int = 50
                   ) -> tuple[np.ndarray | None, dict[str, Any]]:
    """Rotation ``a`` (reference frame -> z-up frame) putting the measured "up" on +z, and a record.

    "Up" is the mean of ``q ⊗ acc ⊗ q*`` (m/s², reference frame) over near-static samples
    (``| |acc| − g | < 0.3 m/s²`` and ``|gyr| < 0.2 rad/s``), or over all samples with a
    reference when fewer than ``min_static`` are static (linear accelerations average out over
    a bounded motion). ``a`` is the shortest-arc rotation, so heading stays arbitrary.
    """
    valid = np.all(np.isfinite(q), axis=1)
    rec: dict[str, Any] = {}
    if valid.sum() < 2:
        rec["skipped"] = "no reference samples"
        return None, rec
    static = valid & _static_mask(acc, gyr)
    use = static if static.sum() >= min_static else valid
    rec["samples"] = "static" if use is static else "all"
    up = np.mean(Q.rotate(q[use], acc[use]), axis=0)
    up /= np.linalg.norm(up)
    rec["up_in_reference"] = [float(v) for v in up]
    rec["tilt_deg"] = float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))
    return Q.from_two_vectors(up, np.array([0.0, 0.0, 1.0])), rec


def consistency(t: np.ndarray, gyr: np.ndarray, acc: np.ndarray, q: np.ndarray, span: int = 1,
                max_lag: int = 0) -> dict[str, float]:
    """How well a sensor -> reference quaternion agrees with the IMU (a diagnostic).

    ``rate_rms_rad_s``: RMS of reference body rate minus gyroscope; ``gravity_deg_median``:
    median angle between the reference's "up" (``q* ⊗ z ⊗ q``, sensor frame) and the measured
    specific force over near-static samples (all samples when too few are static);
    ``misalignment_deg``: the rotation angle a rate-based body alignment would apply.
    NaN where it cannot be computed. ``span`` > 1: rates over that many sample intervals (for a
    reference whose sample-to-sample noise would dominate one-sample rates; recorded as
    ``rate_span_samples``); ``max_lag``: the misalignment's fit searches whole-sample lags too
    (the rate RMS is taken as the samples are paired).
    """
    out = {"rate_rms_rad_s": float("nan"), "gyro_rms_rad_s": float("nan"), "gravity_deg_median": float("nan"),
           "misalignment_deg": float("nan")}
    if span != 1:
        out["rate_span_samples"] = float(span)
    valid = np.all(np.isfinite(q), axis=1)
    if valid.sum() < 3:
        return out
    w_ref, g_mid, ok = _rate_pairs(t, gyr, q, 20.0, None, span)
    if ok.any():
        out["rate_rms_rad_s"] = float(np.sqrt(np.mean(np.sum((w_ref[ok] - g_mid[ok]) ** 2, axis=1))))
        out["gyro_rms_rad_s"] = float(np.sqrt(np.mean(np.sum(g_mid[ok] ** 2, axis=1))))
    static = valid & _static_mask(acc, gyr)
    use = static if static.sum() >= 50 else valid
    up = Q.rotate(Q.conj(q[use]), np.array([0.0, 0.0, 1.0]))
    an = acc[use] / np.linalg.norm(acc[use], axis=1, keepdims=True)
    out["gravity_deg_median"] = float(np.degrees(np.median(np.arccos(np.clip(np.sum(up * an, axis=1), -1, 1)))))
    qb, rec = estimate_body_alignment(t, gyr, q, min_excitation=0.1, span=span, max_lag=max_lag)
    if qb is not None:
        out["misalignment_deg"] = rec["angle_deg"]
    return out


def slerp_resample(t_src: np.ndarray, q_src: np.ndarray, t_dst: np.ndarray, max_gap: float) -> np.ndarray:
    """Reference quaternions at ``t_dst`` by slerp between the bracketing samples of ``t_src``.

    NaN where ``t_dst`` lies outside ``[t_src[0], t_src[-1]]``, where a bracketing sample is NaN,
    or where the bracketing samples are more than ``max_gap`` seconds apart. Times in seconds.
    """
    n = len(t_dst)
    out = np.full((n, 4), np.nan)
    if len(t_src) < 2:
        return out
    j = np.searchsorted(t_src, t_dst, side="right")
    inside = (t_dst >= t_src[0]) & (t_dst <= t_src[-1])
    j = np.clip(j, 1, len(t_src) - 1)
    t0, t1 = t_src[j - 1], t_src[j]
    ok = inside & ((t1 - t0) <= max_gap)
    q0, q1 = q_src[j - 1], q_src[j]
    ok &= np.all(np.isfinite(q0), axis=1) & np.all(np.isfinite(q1), axis=1)
    # exact hits on a sample whose neighbour is missing keep that sample
    hit0 = inside & (t_dst == t0) & np.all(np.isfinite(q0), axis=1)
    hit1 = inside & (t_dst == t1) & np.all(np.isfinite(q1), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(t1 > t0, (t_dst - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)
    if ok.any():
        out[ok] = Q.slerp(q0[ok], q1[ok], u[ok])
    out[hit0 & ~ok] = q0[hit0 & ~ok]
    out[hit1 & ~ok] = q1[hit1 & ~ok]
    return out
