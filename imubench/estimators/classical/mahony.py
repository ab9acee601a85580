"""Mahony's explicit complementary filter (Mahony, Hamel, Pflimlin 2008), PI form.

Per sample, with ``R`` the sensor -> ENU matrix of the current estimate:

- error ``e = â × Rᵀ e_z`` (+ ``m̂ × Rᵀ b`` in 9D, ``b = (0, √(h_x² + h_y²), h_z)``,
  ``h = R m̂``: north along +y, ENU), ``â``, ``m̂`` the normalised measurements;
- integral ``i ← i + K_i e Δt`` (the negative gyroscope bias estimate);
- corrected rate ``ω' = ω + K_p e + i``; ``q ← normalise(q + ½ q ⊗ (0, ω') Δt)``.

This is the algorithm of Madgwick's C implementation of Mahony's filter (``twoKp = 2 K_p``,
``twoKi = 2 K_i`` with half-vectors) and of ``ahrs.filters.Mahony`` (``k_P``, ``k_I``; its
``b`` is ``−i``). Exact-zero accelerometer samples skip the correction (the integral holds);
exact-zero magnetometer samples take the 6D error; the gyroscope is always integrated.
"""
from __future__ import annotations

import math

import numpy as np

from ...core.jit import njit
from ..base import EstimatorTags, Param, register_estimator
from ._common import LANES, Q0_STATES, CompiledFilter, unit3

__all__ = ["Mahony", "Mahony9D", "mahony_kernel", "mahony_grid_kernel", "mahony_step"]


@njit(fastmath=False, error_model="numpy", inline="always")
def mahony_step(w, x, y, z, ix, iy, iz, gx, gy, gz, ax, ay, az, mx, my, mz, h, kp, ki, use_acc,
                use_mag):  # pragma: no cover
    """One Mahony update of the attitude ``(w, x, y, z)`` (sensor -> ENU) and the integral
    ``i``: gyroscope ``g`` rad/s over ``h`` s, corrected from the unit specific force ``a``
    (when ``use_acc``) and the unit field ``m`` (when ``use_mag`` too). Returns the new
    ``(w, x, y, z, ix, iy, iz)``; shared by the scalar and the lock-step grid kernel."""
    if use_acc:
        # predicted gravity direction in the sensor frame: v = Rᵀ e_z
        vx = 2.0 * (x * z - w * y)
        vy = 2.0 * (y * z + w * x)
        vz = 1.0 - 2.0 * (x * x + y * y)
        ex = ay * vz - az * vy
        ey = az * vx - ax * vz
        ez = ax * vy - ay * vx
        if use_mag:
            r00 = 1.0 - 2.0 * (y * y + z * z)
            r01 = 2.0 * (x * y - w * z)
            r02 = 2.0 * (x * z + w * y)
            r10 = 2.0 * (x * y + w * z)
            r11 = 1.0 - 2.0 * (x * x + z * z)
            r12 = 2.0 * (y * z - w * x)
            r20 = 2.0 * (x * z - w * y)
            r21 = 2.0 * (y * z + w * x)
            r22 = 1.0 - 2.0 * (x * x + y * y)
            hx = r00 * mx + r01 * my + r02 * mz
            hy = r10 * mx + r11 * my + r12 * mz
            hz = r20 * mx + r21 * my + r22 * mz
            by = math.sqrt(hx * hx + hy * hy)
            # predicted field direction in the sensor frame: Rᵀ (0, by, hz)
            wx = r10 * by + r20 * hz
            wy = r11 * by + r21 * hz
            wz = r12 * by + r22 * hz
            ex += my * wz - mz * wy
            ey += mz * wx - mx * wz
            ez += mx * wy - my * wx
        ix += ki * ex * h
        iy += ki * ey * h
        iz += ki * ez * h
        gx += kp * ex + ix
        gy += kp * ey + iy
        gz += kp * ez + iz
    hh = 0.5 * h
    qw = w + hh * (-x * gx - y * gy - z * gz)
    qx = x + hh * (w * gx + y * gz - z * gy)
    qy = y + hh * (w * gy - x * gz + z * gx)
    qz = z + hh * (w * gz + x * gy - y * gx)
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return qw * inv, qx * inv, qy * inv, qz * inv, ix, iy, iz


@njit(fastmath=False, error_model="numpy", nogil=True)
def mahony_kernel(gyr, acc, mag, dt, starts, q0, params, out):  # pragma: no cover - compiled
    """Batched Mahony (see ``_common``); ``params[p] = (Kp 1/s, Ki 1/s²)``; 9D when
    ``mag`` has N rows. The integral state starts at zero in every trial."""
    use_mag = mag.shape[0] > 0
    for p in range(params.shape[0]):
        kp = params[p, 0]
        ki = params[p, 1]
        for s in range(starts.shape[0] - 1):
            w, x, y, z = q0[p, s, 0], q0[p, s, 1], q0[p, s, 2], q0[p, s, 3]
            ix = 0.0
            iy = 0.0
            iz = 0.0
            for k in range(starts[s], starts[s + 1]):
                ax, ay, az, ok_a = unit3(acc[k, 0], acc[k, 1], acc[k, 2])
                mx = my = mz = 0.0
                ok_m = False
                if use_mag:
                    mx, my, mz, ok_m = unit3(mag[k, 0], mag[k, 1], mag[k, 2])
                w, x, y, z, ix, iy, iz = mahony_step(w, x, y, z, ix, iy, iz, gyr[k, 0], gyr[k, 1], gyr[k, 2],
                                                     ax, ay, az, mx, my, mz, dt[k], kp, ki, ok_a, ok_m)
                out[p, k, 0] = w
                out[p, k, 1] = x
                out[p, k, 2] = y
                out[p, k, 3] = z


@njit(fastmath=False, error_model="numpy", nogil=True)
def mahony_grid_kernel(gyr, acc, mag, dt, starts, q0, params, out, lo, hi):  # pragma: no cover - compiled
    """:func:`mahony_kernel` for the settings ``lo:hi`` in lock-step; ``out`` is (N, 4, P), only
    its columns ``lo:hi`` written (settings innermost, state padded to whole :data:`LANES`; see
    ``madgwick_grid_kernel``). Releases the GIL."""
    use_mag = mag.shape[0] > 0
    n_set = hi - lo
    n_pad = -(-n_set // LANES) * LANES
    kp = np.empty(n_pad)
    ki = np.empty(n_pad)
    for p in range(n_pad):
        src = lo + min(p, n_set - 1)
        kp[p] = params[src, 0]
        ki[p] = params[src, 1]
    W = np.empty(n_pad)
    X = np.empty(n_pad)
    Y = np.empty(n_pad)
    Z = np.empty(n_pad)
    IX = np.empty(n_pad)
    IY = np.empty(n_pad)
    IZ = np.empty(n_pad)
    for s in range(starts.shape[0] - 1):
        for p in range(n_pad):
            src = lo + min(p, n_set - 1)
            W[p], X[p], Y[p], Z[p] = q0[src, s, 0], q0[src, s, 1], q0[src, s, 2], q0[src, s, 3]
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
            for p in range(n_pad):
                W[p], X[p], Y[p], Z[p], IX[p], IY[p], IZ[p] = mahony_step(
                    W[p], X[p], Y[p], Z[p], IX[p], IY[p], IZ[p], gx, gy, gz, ax, ay, az, mx, my, mz, h, kp[p], ki[p],
                    ok_a, ok_m)
            ow, ox, oy, oz = out[k, 0, lo:hi], out[k, 1, lo:hi], out[k, 2, lo:hi], out[k, 3, lo:hi]
            for p in range(n_set):
                ow[p] = W[p]
                ox[p] = X[p]
                oy[p] = Y[p]
                oz[p] = Z[p]


_MAHONY_HELP = {
    "kp": "proportional gain K_p, 1/s (rad/s of correction per unit vector error)",
    "ki": "integral gain K_i, 1/s² (gyroscope-bias estimation; 0 disables it)",
    "q0": "initial attitude w,x,y,z sensor -> ENU, or None: from the first sample",
}
_MAHONY_SPEC = {"kp": Param("float", 0.0), "ki": Param("float", 0.0), "q0": Param("quat", none_ok=True,
                                                                                  choices=Q0_STATES)}


@register_estimator("mahony")
class Mahony(CompiledFilter):
    """Mahony 6D (gyroscope + accelerometer), PI correction; heading arbitrary. Numba kernel."""

    tags = EstimatorTags(family="classical")
    param_help = dict(_MAHONY_HELP)
    param_spec = dict(_MAHONY_SPEC)
    tuning = "reference defaults (K_p = 0.5 1/s, K_i = 0, Madgwick's C code of Mahony's filter)"
    kernel = staticmethod(mahony_kernel)
    grid_kernel = staticmethod(mahony_grid_kernel)

    def __init__(self, kp: float = 0.5, ki: float = 0.0, q0: tuple[float, float, float, float] | None = None):
        self.kp = kp
        self.ki = ki
        self.q0 = q0

    def kernel_row(self, p):
        return (float(p["kp"]), float(p["ki"]))


@register_estimator("mahony9d")
class Mahony9D(Mahony):
    """Mahony 9D (gyroscope + accelerometer + magnetometer), sensor -> ENU. Numba kernel."""

    tags = EstimatorTags(family="classical", uses_mag=True, estimates_heading=True)
    use_mag = True
    #: checks this estimator is known to fail, with the reason (see imubench.estimators.checks)
    expected_failed_checks = {
        c: "at the reference K_p = 0.5 1/s the magnetometer error (which also acts on inclination) settles "
           "with τ ≈ 25 s from the ~28° heading error of a 12°-off start: ~2° left after 25 s"
        for c in ("check_static_tilt", "check_zero_gyro")
    }
