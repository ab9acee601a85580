"""A quaternion complementary filter (CF) with one time constant.

Per sample, sensor -> ENU:

1. gyroscope strapdown step ``q ← q ⊗ exp(ω Δt / 2)`` (exact exponential);
2. tilt correction: ``a_E = R(q) â`` (measured up direction in the earth frame);
   ``q_a`` = shortest-arc rotation of ``a_E`` onto ``e_z``; ``q ← lerp(1, q_a, k) ⊗ q``
   (normalised linear interpolation towards ``q_a`` by the fraction ``k = Δt / (τ + Δt)``:
   the discrete first-order low-pass with time constant ``τ``);
3. 9D only, heading correction: ``l`` = horizontal part of ``R(q) m̂``; ``q_m`` = rotation
   about ``e_z`` of ``l`` onto north ``e_y``; ``q ← lerp(1, q_m, k_m) ⊗ q`` with ``τ_mag``.
   The magnetometer never changes the inclination.

The corrections are rotations about earth-frame axes (left products), the form of Valenti
et al. (2015) and of the acceleration correction of BasicVQF, with one gain per sensor.
Exact-zero accelerometer (magnetometer) samples skip step 2 (3). ``τ = 0`` trusts the
accelerometer fully (``k = 1``).
"""
from __future__ import annotations

import math

from ...core.jit import njit
from ..base import EstimatorTags, Param, register_estimator
from ._common import Q0_STATES, CompiledFilter, exp_half_step

__all__ = ["ComplementaryFilter", "ComplementaryFilter9D", "cf_kernel"]


@njit(fastmath=False, nogil=True)
def cf_kernel(gyr, acc, mag, dt, starts, q0, params, out):  # pragma: no cover - compiled
    """Batched CF (see ``_common``); ``params[p] = (tau s, tau_mag s)``; 9D when ``mag``
    has N rows."""
    use_mag = mag.shape[0] > 0
    for p in range(params.shape[0]):
        tau = params[p, 0]
        tau_m = params[p, 1]
        for s in range(starts.shape[0] - 1):
            w, x, y, z = q0[p, s, 0], q0[p, s, 1], q0[p, s, 2], q0[p, s, 3]
            for k in range(starts[s], starts[s + 1]):
                h = dt[k]
                # 1. q ⊗ exp(ω h / 2)
                dw, dx, dy, dz = exp_half_step(gyr[k, 0], gyr[k, 1], gyr[k, 2], h)
                nw = w * dw - x * dx - y * dy - z * dz
                nx = w * dx + x * dw + y * dz - z * dy
                ny = w * dy - x * dz + y * dw + z * dx
                nz = w * dz + x * dy - y * dx + z * dw
                w, x, y, z = nw, nx, ny, nz
                # 2. tilt correction towards the accelerometer's up direction
                ax, ay, az = acc[k, 0], acc[k, 1], acc[k, 2]
                an2 = ax * ax + ay * ay + az * az
                if an2 > 0.0:
                    inv = 1.0 / math.sqrt(an2)
                    ax *= inv
                    ay *= inv
                    az *= inv
                    ex = (1.0 - 2.0 * (y * y + z * z)) * ax + 2.0 * (x * y - w * z) * ay + 2.0 * (x * z + w * y) * az
                    ey = 2.0 * (x * y + w * z) * ax + (1.0 - 2.0 * (x * x + z * z)) * ay + 2.0 * (y * z - w * x) * az
                    ez = 2.0 * (x * z - w * y) * ax + 2.0 * (y * z + w * x) * ay + (1.0 - 2.0 * (x * x + y * y)) * az
                    g = h / (tau + h)
                    # shortest arc a_E -> e_z: (1 + a_z, a_y, −a_x, 0) / √(2 + 2 a_z) for unit a_E
                    c2 = 2.0 + 2.0 * ez
                    if c2 > 1e-24:
                        inv = g / math.sqrt(c2)
                        cw = 1.0 - g + inv * (1.0 + ez)
                        cx = inv * ey
                        cy = -inv * ex
                    else:  # upside down: half turn about x
                        cw, cx, cy = 1.0 - g, g, 0.0
                    # lerp(1, q_a, g) ⊗ q; its norm is restored by the final normalisation
                    nw = cw * w - cx * x - cy * y
                    nx = cw * x + cx * w + cy * z
                    ny = cw * y - cx * z + cy * w
                    nz = cw * z + cx * y - cy * x
                    w, x, y, z = nw, nx, ny, nz
                # 3. heading correction towards magnetic north
                if use_mag:
                    mx, my, mz = mag[k, 0], mag[k, 1], mag[k, 2]
                    if mx != 0.0 or my != 0.0 or mz != 0.0:
                        # horizontal part of R(q) m (q is not yet renormalised: R is scaled by |q|²,
                        # which the normalisation of l removes)
                        lx = ((w * w + x * x - y * y - z * z) * mx + 2.0 * (x * y - w * z) * my
                              + 2.0 * (x * z + w * y) * mz)
                        ly = (2.0 * (x * y + w * z) * mx + (w * w - x * x + y * y - z * z) * my
                              + 2.0 * (y * z - w * x) * mz)
                        ln2 = lx * lx + ly * ly
                        if ln2 > 0.0:
                            inv = 1.0 / math.sqrt(ln2)
                            lx *= inv
                            ly *= inv
                            g = h / (tau_m + h)
                            # rotation about e_z taking l onto e_y: (1 + l_y, 0, 0, l_x) / √(2 + 2 l_y)
                            c2 = 2.0 + 2.0 * ly
                            if c2 > 1e-24:
                                inv = g / math.sqrt(c2)
                                cw = 1.0 - g + inv * (1.0 + ly)
                                cz = inv * lx
                            else:  # pointing south: half turn
                                cw, cz = 1.0 - g, g
                            nw = cw * w - cz * z
                            nx = cw * x - cz * y
                            ny = cw * y + cz * x
                            nz = cw * z + cz * w
                            w, x, y, z = nw, nx, ny, nz
                inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
                w *= inv
                x *= inv
                y *= inv
                z *= inv
                out[p, k, 0] = w
                out[p, k, 1] = x
                out[p, k, 2] = y
                out[p, k, 3] = z


@register_estimator("cf")
class ComplementaryFilter(CompiledFilter):
    """Quaternion complementary filter, 6D: gyro integration pulled towards the accelerometer's
    gravity direction with time constant ``tau``; heading arbitrary. Numba kernel."""

    tags = EstimatorTags(family="classical")
    param_help = {
        "tau": "time constant of the tilt correction, s (0: accelerometer only)",
        "q0": "initial attitude w,x,y,z sensor -> ENU, or None: from the first sample",
    }
    param_spec = {"tau": Param("float", 0.0), "q0": Param("quat", none_ok=True, choices=Q0_STATES)}
    tuning = "a priori default (τ = 1 s)"
    kernel = staticmethod(cf_kernel)

    def __init__(self, tau: float = 1.0, q0: tuple[float, float, float, float] | None = None):
        self.tau = tau
        self.q0 = q0

    def kernel_row(self, p):
        tau = float(p["tau"])
        if not tau >= 0:
            raise ValueError(f"cf: tau must be >= 0 s, got {tau}")
        return (tau, tau)


@register_estimator("cf9d")
class ComplementaryFilter9D(CompiledFilter):
    """Quaternion complementary filter, 9D: as ``cf`` plus a heading-only pull towards magnetic
    north with time constant ``tau_mag``; sensor -> ENU. Numba kernel."""

    tags = EstimatorTags(family="classical", uses_mag=True, estimates_heading=True)
    param_help = {
        "tau": "time constant of the tilt correction, s (0: accelerometer only)",
        "tau_mag": "time constant of the heading correction, s; None: same as tau",
        "q0": "initial attitude w,x,y,z sensor -> ENU, or None: from the first sample",
    }
    param_spec = {"tau": Param("float", 0.0), "tau_mag": Param("float", 0.0, none_ok=True),
                  "q0": Param("quat", none_ok=True, choices=Q0_STATES)}
    tuning = "a priori default (τ = τ_mag = 1 s)"
    kernel = staticmethod(cf_kernel)
    use_mag = True

    def __init__(self, tau: float = 1.0, tau_mag: float | None = None,
                 q0: tuple[float, float, float, float] | None = None):
        self.tau = tau
        self.tau_mag = tau_mag
        self.q0 = q0

    def kernel_row(self, p):
        tau = float(p["tau"])
        tau_m = tau if p["tau_mag"] is None else float(p["tau_mag"])
        if not (tau >= 0 and tau_m >= 0):
            raise ValueError(f"cf9d: tau and tau_mag must be >= 0 s, got {tau}, {tau_m}")
        return (tau, tau_m)
