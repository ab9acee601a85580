"""Madgwick's gradient-descent filter (Madgwick 2010; Madgwick, Harrison, Vaidyanathan 2011).

Per sample: the gyroscope rate of the quaternion ``q̇ = ½ q ⊗ (0, ω)`` minus ``β`` times the
normalised gradient of ``½‖f‖²``, Euler-integrated, then renormalised. The objective
stacks ``f_g = Rᵀ e_z − â`` (gravity; ``â`` the normalised specific force, which points up
at rest) and, in 9D, ``f_m = Rᵀ b − m̂`` with the earth-frame reference field
``b = (√(h_x² + h_y²), 0, h_z)``, ``h = R m̂``, in Madgwick's frame NWU (north along +x); the
kernel converts from and to sensor -> ENU at its boundaries. Exact-zero accelerometer samples skip
the correction; exact-zero magnetometer samples fall back to the 6D step; the gyroscope is
integrated whatever its value (``ahrs`` skips the whole update on an exact-zero gyroscope
sample, so a static trial never converges there).
A gradient of norm ≤ 1e-12 (estimate and measurement agree to ~1e-12 rad, e.g. at sample 0
when the initial attitude was computed from it) gives no step: normalised, its direction
would be rounding noise, and Madgwick's C code and ``ahrs`` step by ``β Δt`` along it.

``legacy_c=True`` reproduces the factor-2 error of Madgwick's C (and C#) code, used for
BROAD's published results: the variables named ``_2bx``, ``_2bz`` hold ``b_x``, ``b_z``, so
the reference field is ``b/2`` (BROAD issue #1).
"""
from __future__ import annotations

import math

import numpy as np

from ...core.jit import njit
from ..base import EstimatorTags, Param, register_estimator
from ._common import LANES, Q0_STATES, CompiledFilter, as_bool, unit3

__all__ = ["Madgwick", "Madgwick9D", "madgwick_kernel", "madgwick_grid_kernel", "madgwick_step"]


#: gradient norm below which the correction is skipped (see the kernel)
GRADIENT_EPS = 1e-12
#: cos 45° = sin 45°: the rotation NWU -> ENU is +90° about the vertical, (C, 0, 0, C)
C45 = math.sqrt(0.5)


@njit(fastmath=False, error_model="numpy", inline="always")
def madgwick_step(w, x, y, z, gx, gy, gz, ax, ay, az, mx, my, mz, h, beta, mscale, use_acc,
                  use_mag):  # pragma: no cover
    """One Madgwick update of the NWU state ``(w, x, y, z)``: gyroscope ``g`` rad/s over
    ``h`` s, corrected along the gradient from the unit specific force ``a`` (when
    ``use_acc``) and the unit field ``m`` (when ``use_mag`` too). Returns the new state.

    Shared by the scalar and the lock-step grid kernel, so both compute the same bits; the
    gradient threshold is a select, not a jump, so that the grid loop over settings vectorises.
    """
    # quaternion rate from the gyroscope: ½ q ⊗ (0, ω)
    qdw = 0.5 * (-x * gx - y * gy - z * gz)
    qdx = 0.5 * (w * gx + y * gz - z * gy)
    qdy = 0.5 * (w * gy - x * gz + z * gx)
    qdz = 0.5 * (w * gz + x * gy - y * gx)
    if use_acc:
        # gravity: f_g = Rᵀ e_z − â and the gradient J_gᵀ f_g
        f0 = 2.0 * (x * z - w * y) - ax
        f1 = 2.0 * (w * x + y * z) - ay
        f2 = 2.0 * (0.5 - x * x - y * y) - az
        s0 = -2.0 * y * f0 + 2.0 * x * f1
        s1 = 2.0 * z * f0 + 2.0 * w * f1 - 4.0 * x * f2
        s2 = -2.0 * w * f0 + 2.0 * z * f1 - 4.0 * y * f2
        s3 = 2.0 * x * f0 + 2.0 * y * f1
        if use_mag:
            # measured field in the earth frame h = R m̂; reference b = (|h_xy|, 0, h_z)
            hx = (1.0 - 2.0 * (y * y + z * z)) * mx + 2.0 * (x * y - w * z) * my + 2.0 * (x * z + w * y) * mz
            hy = 2.0 * (x * y + w * z) * mx + (1.0 - 2.0 * (x * x + z * z)) * my + 2.0 * (y * z - w * x) * mz
            hz = 2.0 * (x * z - w * y) * mx + 2.0 * (y * z + w * x) * my + (1.0 - 2.0 * (x * x + y * y)) * mz
            bx = math.sqrt(hx * hx + hy * hy) * mscale
            bz = hz * mscale
            # f_m = Rᵀ b − m̂ and the gradient J_mᵀ f_m (Madgwick 2010, eqs. 29-30)
            m0 = 2.0 * bx * (0.5 - y * y - z * z) + 2.0 * bz * (x * z - w * y) - mx
            m1 = 2.0 * bx * (x * y - w * z) + 2.0 * bz * (w * x + y * z) - my
            m2 = 2.0 * bx * (w * y + x * z) + 2.0 * bz * (0.5 - x * x - y * y) - mz
            s0 += -2.0 * bz * y * m0 + (-2.0 * bx * z + 2.0 * bz * x) * m1 + 2.0 * bx * y * m2
            s1 += 2.0 * bz * z * m0 + (2.0 * bx * y + 2.0 * bz * w) * m1 + (2.0 * bx * z - 4.0 * bz * x) * m2
            s2 += (-4.0 * bx * y - 2.0 * bz * w) * m0 + (2.0 * bx * x + 2.0 * bz * z) * m1 \
                + (2.0 * bx * w - 4.0 * bz * y) * m2
            s3 += (-4.0 * bx * z + 2.0 * bz * x) * m0 + (-2.0 * bx * w + 2.0 * bz * y) * m1 \
                + 2.0 * bx * x * m2
        sn = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2 + s3 * s3)
        # below 1e-12 the estimate already agrees with the measurement and the normalised
        # gradient's direction is rounding noise: no step
        step = sn > GRADIENT_EPS
        inv = beta / sn
        qdw = qdw - inv * s0 if step else qdw
        qdx = qdx - inv * s1 if step else qdx
        qdy = qdy - inv * s2 if step else qdy
        qdz = qdz - inv * s3 if step else qdz
    w += qdw * h
    x += qdx * h
    y += qdy * h
    z += qdz * h
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * inv, x * inv, y * inv, z * inv


@njit(fastmath=False, error_model="numpy", nogil=True)
def madgwick_kernel(gyr, acc, mag, dt, starts, q0, params, out):  # pragma: no cover - compiled
    """Batched Madgwick (see ``_common``); ``params[p] = (beta rad/s, mag_ref_scale)``;
    9D when ``mag`` has N rows, 6D when it has none.

    The state is kept in Madgwick's own earth frame NWU (``q_NWU = (C,0,0,-C) ⊗ q_ENU``), so
    that the objective and its gradient are literally Madgwick's (their non-homogeneous forms
    such as ``0.5 − y² − z²`` are not invariant under a change of earth frame off the unit
    sphere, and the gradient is normalised). Inputs and outputs are sensor -> ENU.
    """
    use_mag = mag.shape[0] > 0
    for p in range(params.shape[0]):
        beta = params[p, 0]
        mscale = params[p, 1]
        for s in range(starts.shape[0] - 1):
            # ENU -> NWU: (C, 0, 0, -C) ⊗ q
            ew, ex, ey, ez = q0[p, s, 0], q0[p, s, 1], q0[p, s, 2], q0[p, s, 3]
            w = C45 * (ew + ez)
            x = C45 * (ex + ey)
            y = C45 * (ey - ex)
            z = C45 * (ez - ew)
            for k in range(starts[s], starts[s + 1]):
                ax, ay, az, ok_a = unit3(acc[k, 0], acc[k, 1], acc[k, 2])
                mx = my = mz = 0.0
                ok_m = False
                if use_mag:
                    mx, my, mz, ok_m = unit3(mag[k, 0], mag[k, 1], mag[k, 2])
                w, x, y, z = madgwick_step(w, x, y, z, gyr[k, 0], gyr[k, 1], gyr[k, 2], ax, ay, az, mx, my, mz,
                                           dt[k], beta, mscale, ok_a, ok_m)
                # NWU -> ENU: (C, 0, 0, C) ⊗ q
                out[p, k, 0] = C45 * (w - z)
                out[p, k, 1] = C45 * (x - y)
                out[p, k, 2] = C45 * (y + x)
                out[p, k, 3] = C45 * (z + w)


@njit(fastmath=False, error_model="numpy", nogil=True)
def madgwick_grid_kernel(gyr, acc, mag, dt, starts, q0, params, out, lo, hi):  # pragma: no cover - compiled
    """:func:`madgwick_kernel` for the settings ``lo:hi`` in lock-step: the same convention, except
    ``out`` is (N, 4, P) (structure of arrays, settings innermost) and only its columns ``lo:hi``
    are written. The loop over settings is innermost, so the independent dependency chains fill
    the vector lanes (AVX2: 4); the state is padded to a whole number of :data:`LANES` (the pad
    repeats the last setting and is never written out), so no setting runs in a scalar remainder
    loop. Releases the GIL: threads may run disjoint ``lo:hi`` of one ``out``."""
    use_mag = mag.shape[0] > 0
    n_set = hi - lo
    n_pad = -(-n_set // LANES) * LANES
    beta = np.empty(n_pad)
    mscale = np.empty(n_pad)
    for p in range(n_pad):
        src = lo + min(p, n_set - 1)
        beta[p] = params[src, 0]
        mscale[p] = params[src, 1]
    W = np.empty(n_pad)
    X = np.empty(n_pad)
    Y = np.empty(n_pad)
    Z = np.empty(n_pad)
    for s in range(starts.shape[0] - 1):
        for p in range(n_pad):
            src = lo + min(p, n_set - 1)
            ew, ex, ey, ez = q0[src, s, 0], q0[src, s, 1], q0[src, s, 2], q0[src, s, 3]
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
            for p in range(n_pad):
                W[p], X[p], Y[p], Z[p] = madgwick_step(W[p], X[p], Y[p], Z[p], gx, gy, gz, ax, ay, az, mx, my, mz,
                                                       h, beta[p], mscale[p], ok_a, ok_m)
            # NWU -> ENU: (C, 0, 0, C) ⊗ q, for the real settings only
            ow, ox, oy, oz = out[k, 0, lo:hi], out[k, 1, lo:hi], out[k, 2, lo:hi], out[k, 3, lo:hi]
            for p in range(n_set):
                w, x, y, z = W[p], X[p], Y[p], Z[p]
                ow[p] = C45 * (w - z)
                ox[p] = C45 * (x - y)
                oy[p] = C45 * (y + x)
                oz[p] = C45 * (z + w)


_MADGWICK_HELP = {
    "beta": "gradient-descent gain β, rad/s (rate at which the correction rotates the estimate)",
    "q0": "initial attitude w,x,y,z sensor -> ENU, or None: from the first sample",
}
_MADGWICK_SPEC = {"beta": Param("float", 0.0), "q0": Param("quat", none_ok=True, choices=Q0_STATES)}


@register_estimator("madgwick")
class Madgwick(CompiledFilter):
    """Madgwick 6D (gyroscope + accelerometer); heading arbitrary. Numba kernel."""

    tags = EstimatorTags(family="classical")
    param_help = dict(_MADGWICK_HELP)
    param_spec = dict(_MADGWICK_SPEC)
    tuning = "reference defaults (β = 0.1 rad/s, Madgwick's C code)"
    kernel = staticmethod(madgwick_kernel)
    grid_kernel = staticmethod(madgwick_grid_kernel)

    def __init__(self, beta: float = 0.1, q0: tuple[float, float, float, float] | None = None):
        self.beta = beta
        self.q0 = q0

    def kernel_row(self, p):
        return (float(p["beta"]), 1.0)


@register_estimator("madgwick9d")
class Madgwick9D(CompiledFilter):
    """Madgwick 9D (MARG: gyroscope + accelerometer + magnetometer), sensor -> ENU. Numba kernel."""

    tags = EstimatorTags(family="classical", uses_mag=True, estimates_heading=True)
    param_help = {**_MADGWICK_HELP,
                  "legacy_c": "reproduce the factor-2 error of Madgwick's C code in the magnetic "
                              "reference (BROAD's published numbers); off = the corrected filter"}
    param_spec = {**_MADGWICK_SPEC, "legacy_c": Param("bool")}
    tuning = "reference defaults (β = 0.1 rad/s, Madgwick's C code)"
    kernel = staticmethod(madgwick_kernel)
    grid_kernel = staticmethod(madgwick_grid_kernel)
    use_mag = True

    def __init__(self, beta: float = 0.1, legacy_c: bool = False,
                 q0: tuple[float, float, float, float] | None = None):
        self.beta = beta
        self.legacy_c = legacy_c
        self.q0 = q0

    def kernel_row(self, p):
        return (float(p["beta"]), 0.5 if as_bool(p["legacy_c"]) else 1.0)

