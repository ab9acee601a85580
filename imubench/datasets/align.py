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


__all__ = ["reference_rate", "kabsch", "estimate_body_alignment", "estimate_level", "consistency", "slerp_resample"]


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


def _rate_pairs(t, gyr, q, max_rate, clip_level):
    w_ref = reference_rate(t, q)
    g_mid = 0.5 * (gyr[1:] + gyr[:-1])
    ok = np.all(np.isfinite(w_ref), axis=1)
    # |ω|·Δt near π aliases (the sampled rotation wraps); saturated gyro samples lie
    ok &= np.linalg.norm(w_ref, axis=1) * np.diff(t) < 0.5
    ok &= np.linalg.norm(w_ref, axis=1) < max_rate
    if clip_level is not None:
        ok &= np.all(np.abs(gyr[1:]) < clip_level, axis=1) & np.all(np.abs(gyr[:-1]) < clip_level, axis=1)
    return w_ref, g_mid, ok


def estimate_body_alignment(t: np.ndarray, gyr: np.ndarray, q: np.ndarray, *, max_rate: float = 20.0,
                            clip_level: float | None = None, min_pairs: int = 200,
                            min_excitation: float = 0.05) -> tuple[np.ndarray | None, dict[str, Any]]:
    """Constant rotation ``b`` (unit quaternion, IMU -> reference body) from rates, and a record.

    ``t`` s (N,), ``gyr`` rad/s (N, 3) IMU frame, ``q`` (N, 4) reference body -> reference.
    Returns ``(None, record)`` when the motion does not determine the rotation: fewer than
    ``min_pairs`` usable sample pairs, or rotation about essentially one axis (the second
    singular value of the rate matrix below ``min_excitation`` times the first). A sub-sample
    time offset between gyroscope and reference (``time_offset_s``, within ±1 period) is fitted
    jointly and recorded, not applied. The record holds the rotation angle and rotation vector
    (deg) and the RMS rate residual before/after (rad/s).
    """
    w_ref, g_mid, ok = _rate_pairs(t, gyr, q, max_rate, clip_level)
    rec: dict[str, Any] = {"pairs": int(ok.sum())}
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
    t_mid = 0.5 * (t[1:] + t[:-1])
    gdot = np.gradient(g_mid, t_mid, axis=0)[ok]
    period = float(np.median(np.diff(t)))
    tau = 0.0
    for _ in range(8):
        R = kabsch(a + tau * gdot, b)
        rg = gdot @ R.T
        den = float(np.sum(rg * rg))
        tau_new = float(np.clip(np.sum((b - a @ R.T) * rg) / den, -period, period)) if den > 0 else 0.0
        if abs(tau_new - tau) < 1e-4 * period:
            tau = tau_new
            break
        tau = tau_new
    R = kabsch(a + tau * gdot, b)
    qb = Q.from_matrix(R)
    axis, angle = Q.to_axis_angle(qb)
    rec["time_offset_s"] = tau
    rec["rms_after_rad_s"] = float(np.sqrt(np.mean(np.sum((b - (a + tau * gdot) @ R.T) ** 2, axis=1))))
    rec["angle_deg"] = float(np.degrees(angle))
    rec["rotvec_deg"] = [float(v) for v in np.degrees(axis * angle)]
    rec["quat_wxyz"] = [float(v) for v in qb]
    return qb, rec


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


def consistency(t: np.ndarray, gyr: np.ndarray, acc: np.ndarray, q: np.ndarray) -> dict[str, float]:
    """How well a sensor -> reference quaternion agrees with the IMU (a diagnostic).

    ``rate_rms_rad_s``: RMS of reference body rate minus gyroscope; ``gravity_deg_median``:
    median angle between the reference's "up" (``q* ⊗ z ⊗ q``, sensor frame) and the measured
    specific force over near-static samples (all samples when too few are static);
    ``misalignment_deg``: the rotation angle a rate-based body alignment would apply.
    NaN where it cannot be computed.
    """
    out = {"rate_rms_rad_s": float("nan"), "gyro_rms_rad_s": float("nan"), "gravity_deg_median": float("nan"),
           "misalignment_deg": float("nan")}
    valid = np.all(np.isfinite(q), axis=1)
    if valid.sum() < 3:
        return out
    w_ref, g_mid, ok = _rate_pairs(t, gyr, q, 20.0, None)
    if ok.any():
        out["rate_rms_rad_s"] = float(np.sqrt(np.mean(np.sum((w_ref[ok] - g_mid[ok]) ** 2, axis=1))))
        out["gyro_rms_rad_s"] = float(np.sqrt(np.mean(np.sum(g_mid[ok] ** 2, axis=1))))
    static = valid & _static_mask(acc, gyr)
    use = static if static.sum() >= 50 else valid
    up = Q.rotate(Q.conj(q[use]), np.array([0.0, 0.0, 1.0]))
    an = acc[use] / np.linalg.norm(acc[use], axis=1, keepdims=True)
    out["gravity_deg_median"] = float(np.degrees(np.median(np.arccos(np.clip(np.sum(up * an, axis=1), -1, 1)))))
    qb, rec = estimate_body_alignment(t, gyr, q, min_excitation=0.1)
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
