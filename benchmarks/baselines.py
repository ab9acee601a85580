"""Previous code paths kept as benchmark baselines where the library no longer has them:
the EKF twin before the shared Joseph helper (dense 7 × 7 products of ``I − K H``), as it was at
commit 07f1337, and the array kernel with the shared Joseph helper that followed it (state and
scratch matrices in small numpy arrays, the updates as separate compiled calls), as it was at commit
8a0f940, before the straight-line scalar steps of ``_ekf_steps``; the lock-step grid kernels and the
grid metric pass as they were at commit 8a0f940 (unpadded settings loop, one thread; the metric pass
reordering the kernel's (N, 4, P) output to (P, N, 4) and walking one setting at a time with libm's
``atan2``) (issue 17); Model A's inference before its per-axis branch and three-pass Mish (commit
8a0f940, issue 16). Never imported by the package; ``bench_speed`` times them against today's code."""
from __future__ import annotations

import math

import numba
import numpy as np

from imubench.core.fastmetrics import _grid_metrics
from imubench.estimators.classical._common import exp_half_step, unit3
from imubench.estimators.classical.ekf import HORIZONTAL_EPS, P0_QUAT_SIGMA
from imubench.estimators.classical.madgwick import C45, madgwick_step
from imubench.estimators.classical.mahony import mahony_step


@numba.njit(cache=True, fastmath=False)
def _update_dense(x, P, zv, dy, dz, r, H, PHT, S, SI, K, IKH, T, hv):  # pragma: no cover - compiled
    """One filterpy-style EKF update with the measurement ``q* ⊗ (0, 0, dy, dz) ⊗ q``."""
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    hv[0] = 2.0 * (qx * qy + w * qz) * dy + 2.0 * (qx * qz - w * qy) * dz
    hv[1] = (w * w - qx * qx + qy * qy - qz * qz) * dy + 2.0 * (qy * qz + w * qx) * dz
    hv[2] = 2.0 * (qy * qz - w * qx) * dy + (w * w - qx * qx - qy * qy + qz * qz) * dz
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
            acc_ = 0.0
            for m in range(4):
                acc_ += P[i, m] * H[j, m]
            PHT[i, j] = acc_
    for i in range(3):
        for j in range(3):
            acc_ = 0.0
            for m in range(4):
                acc_ += H[i, m] * PHT[m, j]
            S[i, j] = acc_ + (r if i == j else 0.0)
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
    y0 = zv[0] - hv[0]
    y1 = zv[1] - hv[1]
    y2 = zv[2] - hv[2]
    for i in range(7):
        x[i] += K[i, 0] * y0 + K[i, 1] * y1 + K[i, 2] * y2
    # Joseph form: P = (I − K H) P (I − K H)ᵀ + r K Kᵀ
    for i in range(7):
        for j in range(7):
            v = 1.0 if i == j else 0.0
            if j < 4:
                v -= K[i, 0] * H[0, j] + K[i, 1] * H[1, j] + K[i, 2] * H[2, j]
            IKH[i, j] = v
    for i in range(7):
        for j in range(7):
            acc_ = 0.0
            for m in range(7):
                acc_ += IKH[i, m] * P[m, j]
            T[i, j] = acc_
    for i in range(7):
        for j in range(i, 7):
            acc_ = 0.0
            for m in range(7):
                acc_ += T[i, m] * IKH[j, m]
            acc_ += r * (K[i, 0] * K[j, 0] + K[i, 1] * K[j, 1] + K[i, 2] * K[j, 2])
            P[i, j] = acc_
            P[j, i] = acc_
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3])
    for i in range(4):
        x[i] /= n


@numba.njit(cache=True, fastmath=False)
def _heading_update_dense(x, P, mx, my, mz, rm, PH, K1, IKH, T):  # pragma: no cover - compiled
    """The scalar heading update (filterpy's equations with the 1 × 7 tilt-decoupled H)."""
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    u = (1.0 - 2.0 * (qy * qy + qz * qz)) * mx + 2.0 * (qx * qy - w * qz) * my + 2.0 * (qx * qz + w * qy) * mz
    v = 2.0 * (qx * qy + w * qz) * mx + (1.0 - 2.0 * (qx * qx + qz * qz)) * my + 2.0 * (qy * qz - w * qx) * mz
    n2 = u * u + v * v
    if n2 <= HORIZONTAL_EPS:
        return
    h0 = 2.0 * qz
    h1 = 2.0 * qy
    h2 = -2.0 * qx
    h3 = -2.0 * w
    r = rm / n2
    for i in range(7):
        PH[i] = P[i, 0] * h0 + P[i, 1] * h1 + P[i, 2] * h2 + P[i, 3] * h3
    S = h0 * PH[0] + h1 * PH[1] + h2 * PH[2] + h3 * PH[3] + r
    SI = 1.0 / S
    y = 0.0 - math.atan2(u, v)
    for i in range(7):
        K1[i] = PH[i] * SI
        x[i] += K1[i] * y
    for i in range(7):
        for j in range(7):
            v_ = 1.0 if i == j else 0.0
            if j == 0:
                v_ -= K1[i] * h0
            elif j == 1:
                v_ -= K1[i] * h1
            elif j == 2:
                v_ -= K1[i] * h2
            elif j == 3:
                v_ -= K1[i] * h3
            IKH[i, j] = v_
    for i in range(7):
        for j in range(7):
            acc_ = 0.0
            for m in range(7):
                acc_ += IKH[i, m] * P[m, j]
            T[i, j] = acc_
    for i in range(7):
        for j in range(i, 7):
            acc_ = 0.0
            for m in range(7):
                acc_ += T[i, m] * IKH[j, m]
            acc_ += r * K1[i] * K1[j]
            P[i, j] = acc_
            P[j, i] = acc_
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3])
    for i in range(4):
        x[i] /= n


@numba.njit(cache=True, fastmath=False)
def ekf_kernel_dense(gyr, acc, mag, dt, starts, q0, params, out):  # pragma: no cover - compiled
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
    IKH = np.zeros((7, 7))
    T = np.zeros((7, 7))
    hv = np.zeros(3)
    zv = np.zeros(3)
    PH = np.zeros(7)
    K1 = np.zeros(7)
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
                    _update_dense(x, P, zv, 0.0, 1.0, (sa / an) ** 2, H, PHT, S, SI, K, IKH, T, hv)
                if use_mag:
                    mx, my, mz = mag[k, 0], mag[k, 1], mag[k, 2]
                    mn = math.sqrt(mx * mx + my * my + mz * mz)
                    if mn > 0.0:
                        _heading_update_dense(x, P, mx / mn, my / mn, mz / mn, (sm / mn) ** 2, PH, K1, IKH, T)
                out[p, k, 0] = x[0]
                out[p, k, 1] = x[1]
                out[p, k, 2] = x[2]
                out[p, k, 3] = x[3]


# -- the array kernel with the shared Joseph helper (commit 8a0f940) ---------------------------
@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _joseph_arrays(x, P, K, H, nz, r, y, G, T):  # pragma: no cover - compiled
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


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _update_arrays(x, P, zv, dy, dz, r, H, PHT, S, SI, K, y, G, T):  # pragma: no cover - compiled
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
    _joseph_arrays(x, P, K, H, 3, r, y, G, T)


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _heading_update_arrays(x, P, mx, my, mz, rm, H, K, y, G, T):  # pragma: no cover - compiled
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
    _joseph_arrays(x, P, K, H, 1, r, y, G, T)


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def ekf_kernel_arrays(gyr, acc, mag, dt, starts, q0, params, out):  # pragma: no cover - compiled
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
                    _update_arrays(x, P, zv, 0.0, 1.0, (sa / an) ** 2, H, PHT, S, SI, K, y, G, T)
                if use_mag:
                    mx, my, mz = mag[k, 0], mag[k, 1], mag[k, 2]
                    mn = math.sqrt(mx * mx + my * my + mz * mz)
                    if mn > 0.0:
                        _heading_update_arrays(x, P, mx / mn, my / mn, mz / mn, (sm / mn) ** 2, H, K, y, G, T)
                out[p, k, 0] = x[0]
                out[p, k, 1] = x[1]
                out[p, k, 2] = x[2]
                out[p, k, 3] = x[3]


def modela_before(est):
    """A Model A estimator like ``est`` (same weights and parameters) whose network runs inference
    as before: the grouped per-axis convolution over the whole (B, 6F, N) tensor and torch's Mish."""
    import torch

    from imubench.estimators.learned.networks import ModelA

    class ModelABefore(ModelA):
        def forward(self, acc, gyr, fs):
            mish = torch.nn.functional.mish
            a, g, f = self._inputs(acc, gyr, fs)
            x = torch.cat([a, g], dim=-1)
            c = self.pool_layer(mish(self.axis_conv(x.transpose(1, 2))))
            c = self.fuse_noise(mish(self.fuse_conv(c)))
            c = mish(self.fuse_dense.lin(c.transpose(1, 2))).flatten(1)
            h, _ = self.bilstm(x)
            h = mish(self.lstm_dense.lin(self.lstm_drop(h))).flatten(1)
            q = self.out(torch.cat([c, mish(self.fs_dense[0](f)), h], dim=-1))
            return self._head(q)

    net = est._net()
    before = ModelABefore(**net.config())
    before.load_state_dict(net.state_dict())
    return type(est).from_network(before.eval(), dict(est.metadata), **est.get_params())


def modelc_before(est):
    """A Model C estimator like ``est`` (same weights and parameters) whose network runs inference
    as before: torch's channels-first Conv1d (the training-time modules) instead of
    :class:`~imubench.estimators.learned.networks.ChannelsLastConv1d`."""
    import torch

    net = est._net()
    before = type(net)(**net.config())
    before.load_state_dict(net.state_dict())
    for parent in before.modules():
        for name, child in parent.named_children():
            if isinstance(child, torch.nn.Conv1d) and type(child) is not torch.nn.Conv1d:
                plain = torch.nn.Conv1d(child.in_channels, child.out_channels, child.kernel_size, child.stride,
                                        child.padding, child.dilation, child.groups, child.bias is not None)
                plain.load_state_dict(child.state_dict())
                setattr(parent, name, plain)
    return type(est).from_network(before.eval(), dict(est.metadata), **est.get_params())


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def madgwick_grid_kernel_v1(gyr, acc, mag, dt, starts, q0, params, out):  # pragma: no cover - compiled
    """:func:`madgwick_kernel` for many settings in lock-step: the same convention, except
    ``out`` is (N, 4, P) (structure of arrays, settings innermost). The loop over settings is
    innermost, so the P independent dependency chains fill the vector lanes (AVX2: 4)."""
    use_mag = mag.shape[0] > 0
    n_set = params.shape[0]
    beta = np.ascontiguousarray(params[:, 0])
    mscale = np.ascontiguousarray(params[:, 1])
    W = np.empty(n_set)
    X = np.empty(n_set)
    Y = np.empty(n_set)
    Z = np.empty(n_set)
    for s in range(starts.shape[0] - 1):
        for p in range(n_set):
            ew, ex, ey, ez = q0[p, s, 0], q0[p, s, 1], q0[p, s, 2], q0[p, s, 3]
            W[p] = C45 * (ew + ez)
            X[p] = C45 * (ex + ey)
            Y[p] = C45 * (ey - ex)
            Z[p] = C45 * (ez - ew)
        for k in range(starts[s], starts[s + 1]):
            gx, gy, gz, h = gyr[k, 0], gyr[k, 1], gyr[k, 2], dt[k]
            ax, ay, az, ok_a = unit3(acc[k, 0], acc[k, 1], acc[k, 2])
            mx = my = mz = 0.0
            ok_m = False
            if use_mag:
                mx, my, mz, ok_m = unit3(mag[k, 0], mag[k, 1], mag[k, 2])
            ow, ox, oy, oz = out[k, 0], out[k, 1], out[k, 2], out[k, 3]
            for p in range(n_set):
                w, x, y, z = madgwick_step(W[p], X[p], Y[p], Z[p], gx, gy, gz, ax, ay, az, mx, my, mz, h,
                                           beta[p], mscale[p], ok_a, ok_m)
                W[p] = w
                X[p] = x
                Y[p] = y
                Z[p] = z
                ow[p] = C45 * (w - z)
                ox[p] = C45 * (x - y)
                oy[p] = C45 * (y + x)
                oz[p] = C45 * (z + w)


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def mahony_grid_kernel_v1(gyr, acc, mag, dt, starts, q0, params, out):  # pragma: no cover - compiled
    """:func:`mahony_kernel` for many settings in lock-step; ``out`` is (N, 4, P) (settings
    innermost, see ``madgwick_grid_kernel``)."""
    use_mag = mag.shape[0] > 0
    n_set = params.shape[0]
    kp = np.ascontiguousarray(params[:, 0])
    ki = np.ascontiguousarray(params[:, 1])
    W = np.empty(n_set)
    X = np.empty(n_set)
    Y = np.empty(n_set)
    Z = np.empty(n_set)
    IX = np.empty(n_set)
    IY = np.empty(n_set)
    IZ = np.empty(n_set)
    for s in range(starts.shape[0] - 1):
        for p in range(n_set):
            W[p], X[p], Y[p], Z[p] = q0[p, s, 0], q0[p, s, 1], q0[p, s, 2], q0[p, s, 3]
            IX[p] = 0.0
            IY[p] = 0.0
            IZ[p] = 0.0
        for k in range(starts[s], starts[s + 1]):
            gx, gy, gz, h = gyr[k, 0], gyr[k, 1], gyr[k, 2], dt[k]
            ax, ay, az, ok_a = unit3(acc[k, 0], acc[k, 1], acc[k, 2])
            mx = my = mz = 0.0
            ok_m = False
            if use_mag:
                mx, my, mz, ok_m = unit3(mag[k, 0], mag[k, 1], mag[k, 2])
            ow, ox, oy, oz = out[k, 0], out[k, 1], out[k, 2], out[k, 3]
            for p in range(n_set):
                w, x, y, z, ix, iy, iz = mahony_step(W[p], X[p], Y[p], Z[p], IX[p], IY[p], IZ[p], gx, gy, gz,
                                                     ax, ay, az, mx, my, mz, h, kp[p], ki[p], ok_a, ok_m)
                W[p] = w
                X[p] = x
                Y[p] = y
                Z[p] = z
                IX[p] = ix
                IY[p] = iy
                IZ[p] = iz
                ow[p] = w
                ox[p] = x
                oy[p] = y
                oz[p] = z


@numba.njit(cache=True)
def _settings_outermost(soa, out):  # pragma: no cover - compiled
    """``out[p, k, c] = soa[k, c, p]``: (N, 4, P) -> (P, N, 4), reading the source in order
    (P sequential write streams); numpy's copy of the transposed view walks the source with
    a stride of 4P and is ~6x slower."""
    for k in range(soa.shape[0]):
        for c in range(4):
            for p in range(soa.shape[2]):
                out[p, k, c] = soa[k, c, p]


def grid_metrics_v1(q_est, q_ref, eval_mask, metrics):
    """The grid metric pass at commit 8a0f940 on a (P, N, 4) view of a grid kernel's (N, 4, P)
    output: a compiled reorder to (P, N, 4), then one libm pass per setting; (P, 5) deg."""
    from imubench.core.fastmetrics import FAST_METRICS

    mask = np.ascontiguousarray(np.asarray(eval_mask, bool) & np.all(np.isfinite(q_ref), axis=1))
    want = np.array([m in metrics for m in FAST_METRICS])
    out, offsets = np.empty((q_est.shape[0], 5)), np.empty(q_est.shape[0])
    aos = np.empty(q_est.shape)
    _settings_outermost(np.asarray(q_est).transpose(1, 2, 0), aos)
    _grid_metrics(aos, np.where(mask[:, None], q_ref, 0.0), np.empty((0, 4)), mask, want, out, offsets)
    return out
