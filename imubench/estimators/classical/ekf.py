"""Quaternion + gyroscope-bias extended Kalman filter, on filterpy and as a numba twin.

State ``x = (q_w, q_x, q_y, q_z, b_x, b_y, b_z)``: attitude sensor -> ENU and gyroscope bias
(rad/s). Per sample (``Δt`` s, gyroscope ``ω`` rad/s):

- predict: ``δ = exp((ω − b) Δt / 2)``, ``q⁻ = q ⊗ δ``, ``b⁻ = b``;
  ``F = [[M(δ), −Δt/2 Ξ(q)], [0, I]]`` with ``q ⊗ δ = M(δ) q`` and ``q ⊗ (0, v) = Ξ(q) v``;
  ``Q = diag(σ_g² Δt / 4 · Ξ Ξᵀ, σ_b² Δt I)`` (σ_g a noise density: the rotation noise over
  one step has variance σ_g² Δt per axis); ``P⁻ = F P Fᵀ + Q``; ``q⁻`` renormalised.
- accelerometer update (skipped for an exact-zero sample): ``z = â`` (unit),
  ``h(q) = q* ⊗ e_z ⊗ q = (2(xz − wy), 2(yz + wx), w² − x² − y² + z²)``,
  ``R = (σ_a / |a|)² I``.
- magnetometer update (9D; skipped for an exact-zero sample or a vertical field), after the
  accelerometer update: a scalar heading pseudo-measurement ``z = 0``,
  ``h(q) = atan2(u, v)`` with ``(u, v)`` the horizontal part of ``R(q) m̂`` (the angle of the
  measured field east of north), ``R = (σ_m / |m|)² / (u² + v²)``, and the Jacobian taken
  along rotations about the earth vertical only, ``H = −gᵀ / |g|² = (2z, 2y, −2x, −2w, 0, 0, 0)``
  with ``g = ½ e_z ⊗ q`` (tilt-decoupled: the heading of a dipped field also depends on
  tilt, and the full gradient would let magnetic disturbances tilt the estimate).
- each update is filterpy's: ``S = H P Hᵀ + R``, ``K = P Hᵀ S⁻¹``, ``x ← x + K (z − h)``,
  ``P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ`` (Joseph form); then ``q`` is renormalised
  (``P`` is left as it is). One compiled helper ends both updates (``_joseph``).

``P₀ = diag(σ_q0² I₄, σ_b0² I₃)`` with ``σ_q0 = 0.05`` and ``σ_b0 = bias_sigma0``; ``q`` from
the first sample (or ``q0``), ``b = 0``. ``backend="numba"`` (default) runs the twin,
``backend="filterpy"`` runs the same equations through
``filterpy.kalman.ExtendedKalmanFilter`` sample by sample (tens of thousands of samples/s).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ...core.jit import njit
from ...core.trial import Sensors
from ..base import EstimatorTags, Param, register_estimator
from ._common import Q0_STATES, CompiledFilter, exp_half_step, initial_attitude, sample_periods

__all__ = ["EKF", "EKF9D", "ekf_kernel", "ekf_filterpy", "P0_QUAT_SIGMA", "BACKENDS", "DEFAULTS"]

#: standard deviation of the initial quaternion components (≈ 6° of attitude)
P0_QUAT_SIGMA = 0.05
#: squared horizontal fraction of the field below which no heading update is made
HORIZONTAL_EPS = 1e-6
BACKENDS = ("numba", "filterpy")


# -- the equations in numpy (filterpy path) --------------------------------------------------
def _delta(omega: np.ndarray, h: float) -> np.ndarray:
    """exp(ω h / 2) (4,) for ω (3,) rad/s: the kernel's own compiled function."""
    return np.array(exp_half_step(float(omega[0]), float(omega[1]), float(omega[2]), float(h)))


def _xi(q: np.ndarray) -> np.ndarray:
    """Ξ(q) (4, 3): ``q ⊗ (0, v) = Ξ(q) v``."""
    w, x, y, z = q
    return np.array([[-x, -y, -z], [w, -z, y], [z, w, -x], [-y, x, w]])


def _right(d: np.ndarray) -> np.ndarray:
    """M(d) (4, 4): ``q ⊗ d = M(d) q``."""
    dw, dx, dy, dz = d
    return np.array([[dw, -dx, -dy, -dz], [dx, dw, dz, -dy], [dy, -dz, dw, dx], [dz, dy, -dx, dw]])


def _h_vec(q: np.ndarray, dy: float, dz: float) -> np.ndarray:
    """``q* ⊗ (0, 0, dy, dz) ⊗ q`` (3, 1) in homogeneous quadratic form."""
    w, x, y, z = q
    return np.array([[2 * (x * y + w * z) * dy + 2 * (x * z - w * y) * dz],
                     [(w * w - x * x + y * y - z * z) * dy + 2 * (y * z + w * x) * dz],
                     [2 * (y * z - w * x) * dy + (w * w - x * x - y * y + z * z) * dz]])


def _h_jac(q: np.ndarray, dy: float, dz: float) -> np.ndarray:
    """∂h/∂x (3, 7) of :func:`_h_vec` (zero in the bias columns)."""
    w, x, y, z = q
    H = np.zeros((3, 7))
    H[0, :4] = [2 * (z * dy - y * dz), 2 * (y * dy + z * dz), 2 * (x * dy - w * dz), 2 * (w * dy + x * dz)]
    H[1, :4] = [2 * (w * dy + x * dz), 2 * (w * dz - x * dy), 2 * (y * dy + z * dz), 2 * (y * dz - z * dy)]
    H[2, :4] = [2 * (w * dz - x * dy), -2 * (w * dy + x * dz), 2 * (z * dy - y * dz), 2 * (y * dy + z * dz)]
    return H


def _heading_terms(q: np.ndarray, m: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Heading pseudo-measurement for unit ``q``, ``m`` (3,): ``(atan2(u, v), H (1, 7), u² + v²)``
    with ``(u, v)`` the first two components of ``R(q) m`` and the tilt-decoupled ``H``."""
    w, x, y, z = q
    mx, my, mz = m
    u = (1 - 2 * (y * y + z * z)) * mx + 2 * (x * y - w * z) * my + 2 * (x * z + w * y) * mz
    v = 2 * (x * y + w * z) * mx + (1 - 2 * (x * x + z * z)) * my + 2 * (y * z - w * x) * mz
    H = np.zeros((1, 7))
    H[0, :4] = [2.0 * z, 2.0 * y, -2.0 * x, -2.0 * w]
    return math.atan2(u, v), H, u * u + v * v


def ekf_filterpy(gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray | None, dt: np.ndarray, q0: np.ndarray,
                 gyr_noise: float, bias_noise: float, acc_noise: float, mag_noise: float,
                 bias_sigma0: float) -> np.ndarray:
    """The EKF on ``filterpy.kalman.ExtendedKalmanFilter``: (N, 4) sensor -> ENU.

    gyr (N, 3) rad/s, acc (N, 3) m/s², mag (N, 3) µT or None (6D), dt (N,) s, q0 (4,)."""
    from filterpy.kalman import ExtendedKalmanFilter

    class AttitudeEKF(ExtendedKalmanFilter):
        def predict_x(self, u=0):  # nonlinear propagation q ⊗ δ (F and Q are set per step)
            self.x = np.vstack([_right(u) @ self.x[:4], self.x[4:]])

    ekf = AttitudeEKF(dim_x=7, dim_z=3)
    ekf.x = np.concatenate([q0, np.zeros(3)]).reshape(7, 1)
    ekf.P = np.diag([P0_QUAT_SIGMA ** 2] * 4 + [bias_sigma0 ** 2] * 3)
    out = np.empty((len(gyr), 4))
    for k in range(len(gyr)):
        h = float(dt[k])
        q = ekf.x[:4, 0].copy()
        d = _delta(gyr[k] - ekf.x[4:, 0], h)
        xi = _xi(q)
        F = np.eye(7)
        F[:4, :4] = _right(d)
        F[:4, 4:] = -0.5 * h * xi
        Qm = np.zeros((7, 7))
        Qm[:4, :4] = 0.25 * h * gyr_noise ** 2 * (xi @ xi.T)
        Qm[4:, 4:] = bias_noise ** 2 * h * np.eye(3)
        ekf.F, ekf.Q = F, Qm
        ekf.predict(u=d)
        ekf.x[:4] /= np.linalg.norm(ekf.x[:4])
        an = float(np.linalg.norm(acc[k]))
        if an > 0.0:
            z = (acc[k] / an).reshape(3, 1)
            ekf.update(z, HJacobian=lambda x: _h_jac(x[:4, 0], 0.0, 1.0),
                       Hx=lambda x: _h_vec(x[:4, 0], 0.0, 1.0), R=(acc_noise / an) ** 2 * np.eye(3))
            ekf.x[:4] /= np.linalg.norm(ekf.x[:4])
        if mag is not None:
            mn = float(np.linalg.norm(mag[k]))
            if mn > 0.0:
                m = mag[k] / mn
                psi, H, n2 = _heading_terms(ekf.x[:4, 0], m)
                if n2 > HORIZONTAL_EPS:
                    ekf.update(np.zeros((1, 1)), HJacobian=lambda x: H,  # noqa: B023 - used in this update
                               Hx=lambda x: np.array([[psi]]),  # noqa: B023
                               R=np.array([[(mag_noise / mn) ** 2 / n2]]))
                    ekf.x[:4] /= np.linalg.norm(ekf.x[:4])
        out[k] = ekf.x[:4, 0]
    return out


# -- the numba twin ---------------------------------------------------------------------------
@njit(fastmath=False, error_model="numpy")
def _joseph(x, P, K, H, nz, r, y, G, T):  # pragma: no cover - compiled
    """The end of every update (filterpy's equations), for ``nz`` measurement rows whose
    Jacobian ``H`` (nz, 4) is zero in the bias columns: ``x ← x + K y``, then the Joseph form
    ``P ← (I − K H) P (I − K H)ᵀ + r K Kᵀ`` (``R = r I``), then ``q`` renormalised.

    ``I − K H`` differs from the identity only in its first four columns ``G`` (7, 4); the
    products skip the known identity and zero blocks (only exact zeros are left out, in the
    order of the full products)."""
    for i in range(7):
        v = 0.0
        for j in range(nz):
            v += K[i, j] * y[j]
        x[i] += v
    for i in range(7):
        for j in range(4):
            v = K[i, 0] * H[0, j]
            for m in range(1, nz):
                v += K[i, m] * H[m, j]
            G[i, j] = (1.0 if i == j else 0.0) - v
    # T = (I − K H) P: the first four columns of I − K H, plus row i of P for the bias rows
    for i in range(7):
        for j in range(7):
            v = G[i, 0] * P[0, j] + G[i, 1] * P[1, j] + G[i, 2] * P[2, j] + G[i, 3] * P[3, j]
            if i >= 4:
                v += P[i, j]
            T[i, j] = v
    for i in range(7):
        for j in range(i, 7):
            v = T[i, 0] * G[j, 0] + T[i, 1] * G[j, 1] + T[i, 2] * G[j, 2] + T[i, 3] * G[j, 3]
            if j >= 4:
                v += T[i, j]
            kk = K[i, 0] * K[j, 0]
            for m in range(1, nz):
                kk += K[i, m] * K[j, m]
            v += r * kk
            P[i, j] = v
            P[j, i] = v
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3])
    for i in range(4):
        x[i] /= n


@njit(fastmath=False, error_model="numpy")
def _update(x, P, zv, dy, dz, r, H, PHT, S, SI, K, y, G, T):  # pragma: no cover - compiled
    """One filterpy-style EKF update with the measurement ``q* ⊗ (0, 0, dy, dz) ⊗ q``."""
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    h0 = 2.0 * (qx * qy + w * qz) * dy + 2.0 * (qx * qz - w * qy) * dz
    h1 = (w * w - qx * qx + qy * qy - qz * qz) * dy + 2.0 * (qy * qz + w * qx) * dz
    h2 = 2.0 * (qy * qz - w * qx) * dy + (w * w - qx * qx - qy * qy + qz * qz) * dz
    H[0, 0] = 2.0 * (qz * dy - qy * dz)
    H[0, 1] = 2.0 * (qy * dy + qz * dz)
    H[0, 2] = 2.0 * (qx * dy - w * dz)
    H[0, 3] = 2.0 * (w * dy + qx * dz)
    H[1, 0] = 2.0 * (w * dy + qx * dz)
    H[1, 1] = 2.0 * (w * dz - qx * dy)
    H[1, 2] = 2.0 * (qy * dy + qz * dz)
    H[1, 3] = 2.0 * (qy * dz - qz * dy)
    H[2, 0] = 2.0 * (w * dz - qx * dy)
    H[2, 1] = -2.0 * (w * dy + qx * dz)
    H[2, 2] = 2.0 * (qz * dy - qy * dz)
    H[2, 3] = 2.0 * (qy * dy + qz * dz)
    # PHT = P Hᵀ (7, 3); H is zero in the bias columns
    for i in range(7):
        for j in range(3):
            PHT[i, j] = P[i, 0] * H[j, 0] + P[i, 1] * H[j, 1] + P[i, 2] * H[j, 2] + P[i, 3] * H[j, 3]
    for i in range(3):
        for j in range(3):
            v = H[i, 0] * PHT[0, j] + H[i, 1] * PHT[1, j] + H[i, 2] * PHT[2, j] + H[i, 3] * PHT[3, j]
            S[i, j] = v + (r if i == j else 0.0)
    # SI = S⁻¹ (adjugate)
    c00 = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    c01 = S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]
    c02 = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
    det = S[0, 0] * c00 + S[0, 1] * c01 + S[0, 2] * c02
    SI[0, 0] = c00 / det
    SI[1, 0] = c01 / det
    SI[2, 0] = c02 / det
    SI[0, 1] = (S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]) / det
    SI[1, 1] = (S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]) / det
    SI[2, 1] = (S[0, 1] * S[2, 0] - S[0, 0] * S[2, 1]) / det
    SI[0, 2] = (S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]) / det
    SI[1, 2] = (S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]) / det
    SI[2, 2] = (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]) / det
    for i in range(7):
        for j in range(3):
            K[i, j] = PHT[i, 0] * SI[0, j] + PHT[i, 1] * SI[1, j] + PHT[i, 2] * SI[2, j]
    y[0] = zv[0] - h0
    y[1] = zv[1] - h1
    y[2] = zv[2] - h2
    _joseph(x, P, K, H, 3, r, y, G, T)


@njit(fastmath=False, error_model="numpy")
def _heading_update(x, P, mx, my, mz, rm, H, K, y, G, T):  # pragma: no cover - compiled
    """The scalar heading update (filterpy's equations with the 1 × 7 tilt-decoupled H)."""
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    u = (1.0 - 2.0 * (qy * qy + qz * qz)) * mx + 2.0 * (qx * qy - w * qz) * my + 2.0 * (qx * qz + w * qy) * mz
    v = 2.0 * (qx * qy + w * qz) * mx + (1.0 - 2.0 * (qx * qx + qz * qz)) * my + 2.0 * (qy * qz - w * qx) * mz
    n2 = u * u + v * v
    if n2 <= HORIZONTAL_EPS:
        return
    H[0, 0] = 2.0 * qz
    H[0, 1] = 2.0 * qy
    H[0, 2] = -2.0 * qx
    H[0, 3] = -2.0 * w
    r = rm / n2
    for i in range(7):
        K[i, 0] = P[i, 0] * H[0, 0] + P[i, 1] * H[0, 1] + P[i, 2] * H[0, 2] + P[i, 3] * H[0, 3]
    S = H[0, 0] * K[0, 0] + H[0, 1] * K[1, 0] + H[0, 2] * K[2, 0] + H[0, 3] * K[3, 0] + r
    SI = 1.0 / S
    for i in range(7):
        K[i, 0] *= SI
    y[0] = 0.0 - math.atan2(u, v)
    _joseph(x, P, K, H, 1, r, y, G, T)


@njit(fastmath=False, error_model="numpy")
def ekf_kernel(gyr, acc, mag, dt, starts, q0, params, out):  # pragma: no cover - compiled
    """Batched EKF twin (see ``_common``); ``params[p] = (gyr_noise rad/s/√Hz, bias_noise
    rad/s/√s, acc_noise m/s², mag_noise µT, bias_sigma0 rad/s)``; 9D when ``mag`` has N rows."""
    use_mag = mag.shape[0] > 0
    x = np.zeros(7)
    P = np.zeros((7, 7))
    FP = np.zeros((7, 7))
    A = np.zeros((4, 4))
    B = np.zeros((4, 3))
    H = np.zeros((3, 4))
    PHT = np.zeros((7, 3))
    S = np.zeros((3, 3))
    SI = np.zeros((3, 3))
    K = np.zeros((7, 3))
    G = np.zeros((7, 4))
    T = np.zeros((7, 7))
    y = np.zeros(3)
    zv = np.zeros(3)
    for p in range(params.shape[0]):
        sg, sb, sa, sm, sb0 = params[p, 0], params[p, 1], params[p, 2], params[p, 3], params[p, 4]
        for s in range(starts.shape[0] - 1):
            for i in range(4):
                x[i] = q0[p, s, i]
            for i in range(4, 7):
                x[i] = 0.0
            P[:, :] = 0.0
            for i in range(4):
                P[i, i] = P0_QUAT_SIGMA ** 2
            for i in range(4, 7):
                P[i, i] = sb0 * sb0
            for k in range(starts[s], starts[s + 1]):
                h = dt[k]
                w, qx, qy, qz = x[0], x[1], x[2], x[3]
                ox = gyr[k, 0] - x[4]
                oy = gyr[k, 1] - x[5]
                oz = gyr[k, 2] - x[6]
                dw, ddx, ddy, ddz = exp_half_step(ox, oy, oz, h)
                # A = M(δ), B = −h/2 Ξ(q)
                A[0, 0], A[0, 1], A[0, 2], A[0, 3] = dw, -ddx, -ddy, -ddz
                A[1, 0], A[1, 1], A[1, 2], A[1, 3] = ddx, dw, ddz, -ddy
                A[2, 0], A[2, 1], A[2, 2], A[2, 3] = ddy, -ddz, dw, ddx
                A[3, 0], A[3, 1], A[3, 2], A[3, 3] = ddz, ddy, -ddx, dw
                hh = -0.5 * h
                B[0, 0], B[0, 1], B[0, 2] = -qx * hh, -qy * hh, -qz * hh
                B[1, 0], B[1, 1], B[1, 2] = w * hh, -qz * hh, qy * hh
                B[2, 0], B[2, 1], B[2, 2] = qz * hh, w * hh, -qx * hh
                B[3, 0], B[3, 1], B[3, 2] = -qy * hh, qx * hh, w * hh
                # FP = F P with F = [[A, B], [0, I]]
                for i in range(4):
                    for j in range(7):
                        FP[i, j] = (A[i, 0] * P[0, j] + A[i, 1] * P[1, j] + A[i, 2] * P[2, j] + A[i, 3] * P[3, j]
                                    + B[i, 0] * P[4, j] + B[i, 1] * P[5, j] + B[i, 2] * P[6, j])
                for i in range(4, 7):
                    for j in range(7):
                        FP[i, j] = P[i, j]
                # P = FP Fᵀ + Q, Q = diag(σ_g² h/4 Ξ Ξᵀ, σ_b² h I) = diag(σ_g²/h B Bᵀ, σ_b² h I)
                qg = sg * sg / h
                for i in range(7):
                    for j in range(i, 7):
                        if j < 4:
                            v = (FP[i, 0] * A[j, 0] + FP[i, 1] * A[j, 1] + FP[i, 2] * A[j, 2] + FP[i, 3] * A[j, 3]
                                 + FP[i, 4] * B[j, 0] + FP[i, 5] * B[j, 1] + FP[i, 6] * B[j, 2])
                            if i < 4:
                                v += qg * (B[i, 0] * B[j, 0] + B[i, 1] * B[j, 1] + B[i, 2] * B[j, 2])
                        else:
                            v = FP[i, j]
                            if i == j:
                                v += sb * sb * h
                        P[i, j] = v
                        P[j, i] = v
                # x⁻: q ⊗ δ, renormalised
                nw = w * dw - qx * ddx - qy * ddy - qz * ddz
                nx = w * ddx + qx * dw + qy * ddz - qz * ddy
                ny = w * ddy - qx * ddz + qy * dw + qz * ddx
                nz = w * ddz + qx * ddy - qy * ddx + qz * dw
                n = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
                x[0], x[1], x[2], x[3] = nw / n, nx / n, ny / n, nz / n
                ax, ay, az = acc[k, 0], acc[k, 1], acc[k, 2]
                an = math.sqrt(ax * ax + ay * ay + az * az)
                if an > 0.0:
                    zv[0], zv[1], zv[2] = ax / an, ay / an, az / an
                    _update(x, P, zv, 0.0, 1.0, (sa / an) ** 2, H, PHT, S, SI, K, y, G, T)
                if use_mag:
                    mx, my, mz = mag[k, 0], mag[k, 1], mag[k, 2]
                    mn = math.sqrt(mx * mx + my * my + mz * mz)
                    if mn > 0.0:
                        _heading_update(x, P, mx / mn, my / mn, mz / mn, (sm / mn) ** 2, H, K, y, G, T)
                out[p, k, 0] = x[0]
                out[p, k, 1] = x[1]
                out[p, k, 2] = x[2]
                out[p, k, 3] = x[3]


# -- estimators -------------------------------------------------------------------------------
_EKF_HELP = {
    "gyr_noise": "gyroscope noise density (angle random walk incl. model errors), rad/s/√Hz",
    "bias_noise": "gyroscope-bias random walk, rad/s/√s (0 with bias_sigma0 = 0: no bias estimation)",
    "acc_noise": "accelerometer noise incl. unmodelled linear acceleration, m/s² (std per axis)",
    "bias_sigma0": "initial gyroscope-bias standard deviation, rad/s",
    "backend": "'numba' (compiled twin, default) or 'filterpy' (ExtendedKalmanFilter, slow)",
    "q0": "initial attitude w,x,y,z sensor -> ENU, or None: from the first sample",
}
_EKF_SPEC = {
    "gyr_noise": Param("float", 0.0, low_open=True), "bias_noise": Param("float", 0.0),
    "acc_noise": Param("float", 0.0, low_open=True), "bias_sigma0": Param("float", 0.0),
    "backend": Param("str", choices=BACKENDS), "q0": Param("quat", none_ok=True, choices=Q0_STATES),
}
#: default noise parameters, the one place both estimators' signatures and the kernel row read
#: (gyr_noise rad/s/√Hz, bias_noise rad/s/√s, acc_noise m/s², mag_noise µT, bias_sigma0 rad/s)
DEFAULTS = dict(gyr_noise=0.001, bias_noise=1e-4, acc_noise=1.0, mag_noise=1.0, bias_sigma0=0.001)


@register_estimator("ekf")
class EKF(CompiledFilter):
    """Quaternion + gyro-bias EKF, 6D (accelerometer updates); heading arbitrary.
    Numba twin by default, ``backend='filterpy'`` for filterpy's ExtendedKalmanFilter."""

    tags = EstimatorTags(family="classical")
    param_help = dict(_EKF_HELP)
    param_spec = dict(_EKF_SPEC)
    tuning = "chosen on imubench's synthetic and conformance trials (no real data)"
    kernel = staticmethod(ekf_kernel)

    def __init__(self, gyr_noise: float = DEFAULTS["gyr_noise"], bias_noise: float = DEFAULTS["bias_noise"],
                 acc_noise: float = DEFAULTS["acc_noise"], bias_sigma0: float = DEFAULTS["bias_sigma0"],
                 backend: str = "numba",
                 q0: tuple[float, float, float, float] | None = None):
        self.gyr_noise = gyr_noise
        self.bias_noise = bias_noise
        self.acc_noise = acc_noise
        self.bias_sigma0 = bias_sigma0
        self.backend = backend
        self.q0 = q0

    def kernel_row(self, p: Mapping[str, Any]) -> tuple[float, ...]:
        # the 6D filter has no mag_noise (its kernel ignores the column)
        row = tuple(float(p.get(k, DEFAULTS[k])) for k in ("gyr_noise", "bias_noise", "acc_noise",
                                                            "mag_noise", "bias_sigma0"))
        if not (row[0] >= 0 and row[1] >= 0 and row[2] > 0 and row[3] > 0 and row[4] >= 0):
            raise ValueError(f"{self.name}: noise parameters must be >= 0 (acc_noise, mag_noise > 0), got {row}")
        return row

    def _run(self, sensors: Sequence[Sensors], params: Sequence[Mapping[str, Any]]) -> list[np.ndarray]:
        backends = {str(p["backend"]) for p in params}
        if not backends <= set(BACKENDS):
            raise ValueError(f"{self.name}: backend must be one of {BACKENDS}, got {sorted(backends)}")
        if backends == {"numba"}:
            return super()._run(sensors, params)
        out = []
        for s in sensors:
            rows = []
            for p in params:
                row = self.kernel_row(p)
                if p["backend"] == "numba":
                    rows.append(super()._run([s], [p])[0][0])
                    continue
                q0 = initial_attitude(s, self.use_mag, p.get("q0"))
                rows.append(ekf_filterpy(np.asarray(s.gyr), np.asarray(s.acc), s.mag if self.use_mag else None,
                                         sample_periods(s), q0, *row))
            out.append(np.stack(rows))
        return out


@register_estimator("ekf9d")
class EKF9D(EKF):
    """Quaternion + gyro-bias EKF, 9D (accelerometer, then magnetometer updates), sensor -> ENU."""

    tags = EstimatorTags(family="classical", uses_mag=True, estimates_heading=True)
    param_help = {**_EKF_HELP, "mag_noise": "magnetometer noise incl. disturbances, µT (std per axis)"}
    param_spec = {**_EKF_SPEC, "mag_noise": Param("float", 0.0, low_open=True)}
    use_mag = True

    def __init__(self, gyr_noise: float = DEFAULTS["gyr_noise"], bias_noise: float = DEFAULTS["bias_noise"],
                 acc_noise: float = DEFAULTS["acc_noise"], mag_noise: float = DEFAULTS["mag_noise"],
                 bias_sigma0: float = DEFAULTS["bias_sigma0"], backend: str = "numba",
                 q0: tuple[float, float, float, float] | None = None):
        super().__init__(gyr_noise=gyr_noise, bias_noise=bias_noise, acc_noise=acc_noise,
                         bias_sigma0=bias_sigma0, backend=backend, q0=q0)
        self.mag_noise = mag_noise
