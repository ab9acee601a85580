"""Causal exponential averages of the gyroscope-derotated accelerometer, per sample.

For time constants ``τ_j`` (s) the average ``g_j`` is a vector in the sensor frame of the current
sample: at every sample the previous average is turned into the new frame with the gyroscope and
then moved towards the new accelerometer sample,

    g_j[k] = (1 - α_jk) · Δ_k* ⊗ g_j[k-1] ⊗ Δ_k + α_jk · acc[k],   α_jk = 1 - exp(-dt[k] / τ_j),

with ``Δ_k = exp(gyr[k]·dt[k]/2)`` the rotation over the interval ending at sample ``k`` (the
convention of :func:`~imubench.core.quat.integrate_gyro`), and ``g_j[0] = acc[0]`` at a trial's
first sample. Linear
acceleration that averages to zero over ``τ_j`` averages out and gravity remains, with the
gyroscope's drift over about ``τ_j`` (a complementary filter's gravity estimate with gain
``1/τ_j``, one per time constant, no learning). These are the derotated input of the GRU
(``--net derotate=1``); the recursion is exact for any ``dt`` and runs in float64.

``order=2`` replaces each exponential average by the second-order Butterworth low-pass that VQF
uses for its accelerometer (cut-off ``√2/(2π·τ_j)`` Hz, bilinear transform with prewarping at
each sample's ``dt``, direct form I): its last two inputs and outputs are the state, and all four
are turned into each new sample's frame the same way (``--net avg_order=2``).
"""
from __future__ import annotations

import math

import numpy as np

from ...core.jit import njit
from ..classical._common import exp_half_step

__all__ = ["AVERAGE_TAUS", "butterworth2", "derotated_averages"]

#: time constants (s) of the derotated GRU's averages
AVERAGE_TAUS = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)


@njit(fastmath=False)
def _averages_kernel(acc, gyr, dt, taus, g, out):  # pragma: no cover - compiled
    """Advance ``g`` (K, 3) over acc, gyr (N, 3) and dt (N,); ``out`` (N, K, 3) gets every step."""
    n, k = acc.shape[0], taus.shape[0]
    alpha = np.empty(k)
    h_alpha = -1.0                      # the dt the weights were computed for (recomputed when it changes)
    for i in range(n):
        h = dt[i]
        if h != h_alpha:
            for j in range(k):
                alpha[j] = 1.0 - math.exp(-h / taus[j])
            h_alpha = h
        c, sx, sy, sz = exp_half_step(gyr[i, 0], gyr[i, 1], gyr[i, 2], h)
        for j in range(k):
            a = alpha[j]
            _turn(c, -sx, -sy, -sz, g, j, 0)  # Δ* = (c, -s): v' = Δ* ⊗ v ⊗ Δ = R(Δ)^T v
            for m in range(3):
                g[j, m] = (1.0 - a) * g[j, m] + a * acc[i, m]
                out[i, j, m] = g[j, m]


@njit(fastmath=False)
def _turn(c, qx, qy, qz, g, j, o):  # pragma: no cover - compiled
    """``g[j, o:o+3] ← Δ* ⊗ g[j, o:o+3] ⊗ Δ`` for ``Δ* = (c, qx, qy, qz)``."""
    vx, vy, vz = g[j, o], g[j, o + 1], g[j, o + 2]
    tx = 2.0 * (qy * vz - qz * vy)
    ty = 2.0 * (qz * vx - qx * vz)
    tz = 2.0 * (qx * vy - qy * vx)
    g[j, o] = vx + c * tx + (qy * tz - qz * ty)
    g[j, o + 1] = vy + c * ty + (qz * tx - qx * tz)
    g[j, o + 2] = vz + c * tz + (qx * ty - qy * tx)


@njit(fastmath=False)
def butterworth2(h, tau):  # pragma: no cover - compiled
    """``(b0, a1, a2)`` of the second-order Butterworth low-pass with cut-off ``√2/(2π·tau)`` Hz for
    sample period ``h`` (s): bilinear transform with prewarping, ``b1 = 2·b0``, ``b2 = b0``, ``a0 = 1``
    (``scipy.signal.butter(2, fc, fs=1/h)``; the torch twin is ``networks._butter2``)."""
    sqrt2 = math.sqrt(2.0)
    kt = math.tan(h / (sqrt2 * tau))  # tan(π·fc·h)
    k2 = kt * kt
    norm = 1.0 / (1.0 + sqrt2 * kt + k2)
    return k2 * norm, 2.0 * (k2 - 1.0) * norm, (1.0 - sqrt2 * kt + k2) * norm


@njit(fastmath=False)
def _butterworth_kernel(acc, gyr, dt, taus, g, out):  # pragma: no cover - compiled
    """As :func:`_averages_kernel` with second-order Butterworth low-passes: ``g`` (K, 12) = outputs
    y[k-1], y[k-2] and inputs x[k-1], x[k-2] per time constant, in the previous sample's frame."""
    n, k = acc.shape[0], taus.shape[0]
    b0 = np.empty(k)
    a1 = np.empty(k)
    a2 = np.empty(k)
    h_coef = -1.0
    for i in range(n):
        h = dt[i]
        if h != h_coef:
            for j in range(k):
                b0[j], a1[j], a2[j] = butterworth2(h, taus[j])
            h_coef = h
        c, sx, sy, sz = exp_half_step(gyr[i, 0], gyr[i, 1], gyr[i, 2], h)
        for j in range(k):
            for o in range(0, 12, 3):
                _turn(c, -sx, -sy, -sz, g, j, o)
            for m in range(3):
                y = (b0[j] * (acc[i, m] + 2.0 * g[j, 6 + m] + g[j, 9 + m]) - a1[j] * g[j, m]
                     - a2[j] * g[j, 3 + m])
                g[j, 9 + m] = g[j, 6 + m]
                g[j, 6 + m] = acc[i, m]
                g[j, 3 + m] = g[j, m]
                g[j, m] = y
                out[i, j, m] = y


def derotated_averages(acc: np.ndarray, gyr: np.ndarray, dt: np.ndarray | float, taus=AVERAGE_TAUS,
                       state: np.ndarray | None = None, order: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """acc (N, 3) m/s², gyr (N, 3) rad/s, dt (N,) or scalar s -> ``(averages (N, K, 3) m/s², state)``,
    sensor frame of each sample, one row per time constant in ``taus`` (s); ``order`` 1
    (exponential averages, state (K, 3)) or 2 (Butterworth low-passes, state (K, 12): the last two
    outputs, then the last two inputs). ``state`` is the state at the sample before ``acc[0]``
    (None: ``acc[0]`` starts a trial, every average, and with ``order=2`` its whole past, is
    ``acc[0]`` there); the returned one continues, so feeding a trial in pieces equals feeding it at once."""
    if isinstance(order, bool) or order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order!r}")
    acc = np.ascontiguousarray(acc, dtype=np.float64)
    gyr = np.ascontiguousarray(gyr, dtype=np.float64)
    n = len(acc)
    dt = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, dtype=np.float64), (n,)))
    taus = np.ascontiguousarray(taus, dtype=np.float64)
    if acc.ndim != 2 or acc.shape[1] != 3 or gyr.shape != acc.shape:
        raise ValueError(f"expected acc and gyr of shape (N, 3), got {acc.shape} and {gyr.shape}")
    if np.any(taus <= 0):
        raise ValueError(f"time constants must be positive, got {taus.tolist()}")
    out = np.empty((n, len(taus), 3))
    first = 0
    if state is None:                      # a trial's first sample: no interval before it
        g = np.repeat(acc[:1], len(taus), axis=0) if n else np.zeros((len(taus), 3))
        out[:1] = g
        if order == 2:                     # its past: the steady state for acc[0]
            g = np.tile(g, (1, 4))
        first = 1
    else:
        g = np.array(state, dtype=np.float64).reshape(len(taus), 3 if order == 1 else 12)
    if n > first:
        kernel = _averages_kernel if order == 1 else _butterworth_kernel
        kernel(acc[first:], gyr[first:], dt[first:], taus, g, out[first:])
    return out, g
