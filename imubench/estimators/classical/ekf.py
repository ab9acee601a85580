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
  ``P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ`` (Joseph form; the twin multiplies it out as
  ``P − K Cᵀ + (K S − C) Kᵀ`` with ``C = P Hᵀ``, the same value for any gain ``K``); then ``q``
  is renormalised (``P`` is left as it is).

``P₀ = diag(σ_q0² I₄, σ_b0² I₃)`` with ``σ_q0 = 0.05`` and ``σ_b0 = bias_sigma0``; ``q`` from
the first sample (or ``q0``), ``b = 0``. ``backend="numba"`` (default) runs the twin, whose
steps are straight-line scalar code over a tuple state (``_ekf_steps``, written by
``tools/gen_ekf_steps.py``); ``backend="filterpy"`` runs the same equations through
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
from ._ekf_steps import HORIZONTAL_EPS, accel_update, heading_update, initial_state, predict

__all__ = ["EKF", "EKF9D", "ekf_kernel", "ekf_filterpy", "P0_QUAT_SIGMA", "BACKENDS", "DEFAULTS"]

#: standard deviation of the initial quaternion components (≈ 6° of attitude)
P0_QUAT_SIGMA = 0.05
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
@njit(fastmath=False, error_model="numpy", nogil=True)
def ekf_kernel(gyr, acc, mag, dt, starts, q0, params, out):  # pragma: no cover - compiled
    """Batched EKF twin (see ``_common``); ``params[p] = (gyr_noise rad/s/√Hz, bias_noise
    rad/s/√s, acc_noise m/s², mag_noise µT, bias_sigma0 rad/s)``; 9D when ``mag`` has N rows.

    The state (attitude, bias and covariance) is one tuple of scalars that the inlined steps of
    ``_ekf_steps`` pass along, so it stays in registers; nothing is allocated."""
    use_mag = mag.shape[0] > 0
    for p in range(params.shape[0]):
        sg, sb, sa, sm, sb0 = params[p, 0], params[p, 1], params[p, 2], params[p, 3], params[p, 4]
        for s in range(starts.shape[0] - 1):
            st = initial_state(q0[p, s, 0], q0[p, s, 1], q0[p, s, 2], q0[p, s, 3], P0_QUAT_SIGMA ** 2, sb0 * sb0)
            for k in range(starts[s], starts[s + 1]):
                st = predict(st, gyr[k, 0], gyr[k, 1], gyr[k, 2], dt[k], sg, sb)
                ax, ay, az = acc[k, 0], acc[k, 1], acc[k, 2]
                an = math.sqrt(ax * ax + ay * ay + az * az)
                if an > 0.0:
                    st = accel_update(st, ax / an, ay / an, az / an, (sa / an) ** 2)
                if use_mag:
                    mx, my, mz = mag[k, 0], mag[k, 1], mag[k, 2]
                    mn = math.sqrt(mx * mx + my * my + mz * mz)
                    if mn > 0.0:
                        st = heading_update(st, mx / mn, my / mn, mz / mn, (sm / mn) ** 2)
                out[p, k, 0] = st[0]
                out[p, k, 1] = st[1]
                out[p, k, 2] = st[2]
                out[p, k, 3] = st[3]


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
