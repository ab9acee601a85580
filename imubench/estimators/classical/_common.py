"""Shared machinery of the compiled classical filters.

Every compiled filter has one numba kernel with the same calling convention, so that many
trials and many parameter settings run in a single call (grid searches)::

    kernel(gyr, acc, mag, dt, starts, q0, params, out) -> None

- ``gyr`` (N, 3) rad/s, ``acc`` (N, 3) m/s², ``mag`` (N, 3) µT or (0, 3) for 6D: the
  samples of S trials concatenated, sensor frame, C-contiguous float64.
- ``dt`` (N,) s: the period that ends at each sample (see :func:`sample_periods`).
- ``starts`` (S + 1,) int64: trial ``s`` occupies samples ``starts[s]:starts[s+1]``.
- ``q0`` (P, S, 4): initial attitude per setting and trial, sensor -> ENU, ``w, x, y, z``.
- ``params`` (P, K) float64: one row of kernel parameters per setting.
- ``out`` (P, N, 4): written by the kernel; ``out[p, k]`` is the attitude after the update
  with sample ``k`` (sample 0 included), sensor -> ENU.

A filter may add a *grid kernel* ``grid_kernel(gyr, acc, mag, dt, starts, q0, params, out, lo,
hi)``: ``out`` (N, 4, P), the settings ``lo:hi`` stepped in lock-step, settings innermost, so
that the independent recursions fill the vector lanes (a single setting is one serial
dependency chain that no compiler can vectorise); it releases the GIL, and ``estimate_grid``
runs chunks of settings on threads (:mod:`imubench.core.parallel`). Grid and scalar kernel
call one inlined step function, so they compute the same bits; ``estimate_grid`` hands the
grid kernel's output out as (P, N, 4) views.

The sensor arrays and ``dt`` always reach the kernels read-only (a trial's arrays are), so
each kernel is compiled, cached and loaded for one signature only.

The kernels keep no state between calls and never read ``out``.
"""
from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from ...core.jit import njit
from ...core.parallel import LANES, run_chunks
from ...core.trial import Sensors
from ..base import Estimator, EstimatorInputError

__all__ = ["CompiledFilter", "sample_periods", "initial_attitude", "quat_from_acc_mag", "as_bool",
           "exp_half_step", "tilt_q0", "triad_q0", "unit3", "LANES", "NO_MAG", "read_only"]

#: the magnetometer of a 6D kernel call: no rows, read-only like a trial's arrays
NO_MAG = np.zeros((0, 3))
NO_MAG.setflags(write=False)

#: relative agreement (1 ppm) below which measured sample intervals are replaced by 1/fs
UNIFORM_RTOL = 1e-6


@njit(fastmath=False)
def exp_half_step(gx, gy, gz, h):  # pragma: no cover - compiled
    """``exp(ω h / 2)`` as ``(w, x, y, z)`` for ω = (gx, gy, gz) rad/s over h s.

    For a half angle ``a = |ω| h / 2 < 1/8`` (every MEMS rate at ≥ 100 Hz) the Taylor
    series of ``cos a`` and ``sin a / a`` to ``a⁸``, exact to rounding there (the next terms
    are < 3e-16) and free of libm calls and divisions; ``cos``/``sin`` beyond.
    """
    a2 = 0.25 * (gx * gx + gy * gy + gz * gz) * h * h
    if a2 < 0.015625:
        c = 1.0 - a2 / 2.0 * (1.0 - a2 / 12.0 * (1.0 - a2 / 30.0 * (1.0 - a2 / 56.0)))
        sc = 0.5 * h * (1.0 - a2 / 6.0 * (1.0 - a2 / 20.0 * (1.0 - a2 / 42.0 * (1.0 - a2 / 72.0))))
    else:
        a = math.sqrt(a2)
        c = math.cos(a)
        sc = 0.5 * h * math.sin(a) / a
    return c, sc * gx, sc * gy, sc * gz


@njit(fastmath=False, error_model="numpy", inline="always")
def unit3(x, y, z):  # pragma: no cover - compiled
    """``(x, y, z) / |(x, y, z)|`` and whether the norm is > 0 (else the input unchanged)."""
    n = math.sqrt(x * x + y * y + z * z)
    if n > 0.0:
        inv = 1.0 / n
        return x * inv, y * inv, z * inv, True
    return x, y, z, False


#: id(t) -> (weak reference to t, fs, periods): sample_periods of read-only time arrays
_PERIODS: dict[int, tuple[weakref.ref, float, np.ndarray]] = {}


def sample_periods(s: Sensors) -> np.ndarray:
    """Per-sample period (N,), s, for the filter updates.

    The nominal period ``1/fs`` for every sample when all timestamp intervals agree with it
    to 1 ppm (removes timestamp rounding noise, as reference implementations with a fixed
    sampling rate do), otherwise the measured intervals ``Sensors.dt``.

    Remembered per read-only ``t`` (a Trial's: it cannot change) while that array lives, so
    repeated estimates of a trial skip the check and the allocation (~7 % of a Madgwick run);
    the result is read-only.
    """
    t, fs = s.t, float(s.fs)
    hit = _PERIODS.get(id(t))
    if hit is not None and hit[0]() is t and hit[1] == fs and not t.flags.writeable:
        return hit[2]
    dt = np.full(s.n, 1.0 / fs) if _intervals_match(t, fs, UNIFORM_RTOL) else np.ascontiguousarray(s.dt)
    if not t.flags.writeable:
        dt.setflags(write=False)
        key = id(t)
        _PERIODS[key] = (weakref.ref(t, lambda _, k=key: _PERIODS.pop(k, None)), fs, dt)
    return dt


@njit()
def _intervals_match(t, fs, rtol):  # pragma: no cover - compiled
    """All ``|(t[k] − t[k−1])·fs − 1| <= rtol`` (no temporaries)."""
    for k in range(1, t.shape[0]):
        if abs((t[k] - t[k - 1]) * fs - 1.0) > rtol:
            return False
    return True


@njit(error_model="numpy")
def tilt_q0(ax, ay, az):  # pragma: no cover - compiled
    """Sensor -> ENU quaternion ``(w, x, y, z)`` turning one specific-force sample (m/s²)
    onto up: the shortest arc, bit-identical to ``floors.tilt_from_acc`` (the same
    operations on scalars, without numpy's per-call overhead, which costs more than the
    kernel on a short trial). NaN for a zero sample."""
    n = math.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / n, ay / n, az / n
    # a · up and a × up with up = (0, 0, 1), spelled out as numpy evaluates them (the
    # products with 0 and 1 stay: they decide the signs of zeros)
    w = 1.0 + (ax * 0.0 + ay * 0.0 + az * 1.0)
    c0 = ay * 1.0 - az * 0.0
    c1 = az * 0.0 - ax * 1.0
    c2 = ax * 0.0 - ay * 0.0
    if w < 1e-12:  # antiparallel: a half turn about an axis orthogonal to a
        w = 0.0
        c0 = ay * 0.0 - az * 0.0
        c1 = az * 1.0 - ax * 0.0
        c2 = ax * 0.0 - ay * 1.0
        if math.sqrt(c0 * c0 + c1 * c1 + c2 * c2) < 1e-6:
            c0 = ay * 0.0 - az * 1.0
            c1 = az * 0.0 - ax * 0.0
            c2 = ax * 1.0 - ay * 0.0
    m = math.sqrt(w * w + c0 * c0 + c1 * c1 + c2 * c2)
    if not m > 0.0:
        return np.nan, np.nan, np.nan, np.nan
    return w / m, c0 / m, c1 / m, c2 / m


@njit(error_model="numpy")
def triad_q0(ax, ay, az, mx, my, mz):  # pragma: no cover - compiled
    """Sensor -> ENU quaternion ``(w, x, y, z)``, ``w >= 0``, from one accelerometer (m/s²)
    and magnetometer sample: up is the specific-force direction, east ``mag × up``, north
    ``up × east`` (TRIAD with gravity as the primary vector); the rows of the sensor -> earth
    matrix are the earth axes in sensor coordinates; the quaternion by Shepperd's method (the
    largest of trace and diagonal picks the branch, as ``core.quat.from_matrix``).
    Magnetometer parallel to gravity (or zero): heading unobservable, the tilt of ``up``."""
    n = math.sqrt(ax * ax + ay * ay + az * az)
    ux, uy, uz = ax / n, ay / n, az / n
    ex = my * uz - mz * uy
    ey = mz * ux - mx * uz
    ez = mx * uy - my * ux
    ne = math.sqrt(ex * ex + ey * ey + ez * ez)
    if not ne > 0.0:
        return tilt_q0(ux, uy, uz)
    ex, ey, ez = ex / ne, ey / ne, ez / ne
    nx = uy * ez - uz * ey
    ny = uz * ex - ux * ez
    nz = ux * ey - uy * ex
    # R = [[ex, ey, ez], [nx, ny, nz], [ux, uy, uz]]
    tr = ex + ny + uz
    best, top = 0, tr
    if ex > top:
        best, top = 1, ex
    if ny > top:
        best, top = 2, ny
    if uz > top:
        best = 3
    if best == 0:
        w, x, y, z = 1.0 + tr, uy - nz, ez - ux, nx - ey
    elif best == 1:
        w, x, y, z = uy - nz, 1.0 + ex - ny - uz, ey + nx, ez + ux
    elif best == 2:
        w, x, y, z = ez - ux, ey + nx, 1.0 - ex + ny - uz, nz + uy
    else:
        w, x, y, z = nx - ey, ez + ux, nz + uy, 1.0 - ex - ny + uz
    m = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        m = -m
    return w / m, x / m, y / m, z / m


def quat_from_acc_mag(acc: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Sensor -> ENU quaternion (4,) from one accelerometer (m/s²) and magnetometer sample
    (TRIAD, see :func:`triad_q0`)."""
    a = np.asarray(acc, dtype=np.float64)
    m = np.asarray(mag, dtype=np.float64)
    return np.array(triad_q0(float(a[0]), float(a[1]), float(a[2]), float(m[0]), float(m[1]), float(m[2])))


def read_only(a: np.ndarray) -> np.ndarray:
    """``a`` itself when read-only, else a read-only view of it (one kernel signature)."""
    if not a.flags.writeable:
        return a
    v = a.view()
    v.setflags(write=False)
    return v


def as_bool(v: Any) -> bool:
    """A boolean parameter; accepts the strings a command line gives ('true', 'off', '0', ...)."""
    if isinstance(v, str):
        low = v.strip().lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"not a boolean: {v!r}")
    return bool(v)


#: ``q0`` values that name an initial state computed from the first sample
Q0_STATES = ("broad",)


def initial_attitude(s: Sensors, use_mag: bool, q0: Any = None) -> np.ndarray:
    """Initial attitude (4,), sensor -> ENU: ``q0`` if given (normalised); ``"broad"``: BROAD's
    example code's initial state from the first accelerometer and magnetometer samples
    (:func:`~imubench.estimators.classical.conventions.broad_initial_quat`; needs a
    magnetometer); else from the first sample (accelerometer tilt for 6D, accelerometer +
    magnetometer TRIAD for 9D). ``q0`` was checked once, by the estimator's ``param_spec``
    (``Param("quat", choices=Q0_STATES)``: 4 finite numbers, not all zero), before any estimate."""
    if isinstance(q0, str) and q0.strip().lower() == "broad":
        if s.mag is None:
            raise EstimatorInputError("q0='broad' (BROAD's initial state) needs a magnetometer; the trial has none")
        from .conventions import broad_initial_quat
        return broad_initial_quat(s.acc[0], s.mag[0])
    if q0 is not None:
        given = np.asarray(q0, dtype=np.float64)
        return given / np.linalg.norm(given)
    if use_mag and s.mag is not None:
        return quat_from_acc_mag(s.acc[0], s.mag[0])
    a = s.acc[0]
    return np.array(tilt_q0(float(a[0]), float(a[1]), float(a[2])))


class CompiledFilter(Estimator):
    """Base of the numba filters: one kernel call for many trials and parameter settings.

    Subclasses set ``kernel = staticmethod(numba_kernel)`` (see the module docstring),
    ``use_mag`` and implement ``kernel_row(params) -> tuple of floats`` (one row of the
    kernel's ``params``).
    """

    kernel: ClassVar[Callable[..., None]]
    #: the same filter stepping all settings in lock-step, ``out`` (N, 4, P); used when P > 1
    grid_kernel: ClassVar[Callable[..., None] | None] = None
    use_mag: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "grid_threads_safe" not in cls.__dict__:  # the kernels say: compiled with nogil=True
            kernels = [k for k in (getattr(cls, "kernel", None), cls.grid_kernel) if k is not None]
            cls.grid_threads_safe = bool(kernels) and all(getattr(k, "options", {}).get("nogil") for k in kernels)

    def kernel_row(self, params: Mapping[str, Any]) -> tuple[float, ...]:
        raise NotImplementedError

    def _estimate(self, s: Sensors) -> np.ndarray:
        return self._run([s], [self.get_params()])[0][0]

    def _estimate_grid(self, sensors: Sequence[Sensors], params: Sequence[Mapping[str, Any]]) -> list[np.ndarray]:
        return self._run(sensors, params)

    def _run(self, sensors: Sequence[Sensors], params: Sequence[Mapping[str, Any]]) -> list[np.ndarray]:
        use_mag = self.use_mag
        lengths = np.array([s.n for s in sensors], dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        def cat(arrs):  # one trial: no copy of contiguous float64 data; read-only as a trial's
            return read_only(np.ascontiguousarray(arrs[0] if len(arrs) == 1 else np.concatenate(arrs),
                                                  dtype=np.float64))

        gyr = cat([s.gyr for s in sensors])
        acc = cat([s.acc for s in sensors])
        mag = cat([s.mag for s in sensors]) if use_mag else NO_MAG
        dt = cat([sample_periods(s) for s in sensors])
        rows = np.array([self.kernel_row(p) for p in params], dtype=np.float64).reshape(len(params), -1)
        q0 = np.empty((len(params), len(sensors), 4))
        for j, s in enumerate(sensors):
            default = None
            for i, p in enumerate(params):
                if p.get("q0") is None:
                    if default is None:
                        default = initial_attitude(s, use_mag)
                    q0[i, j] = default
                else:
                    q0[i, j] = initial_attitude(s, use_mag, p["q0"])
        if self.grid_kernel is not None and len(params) > 1:
            # settings innermost: (N, 4, P), handed out as (P, N, 4) views without a copy
            soa = np.empty((int(starts[-1]), 4, len(params)))
            kernel = self.grid_kernel
            run_chunks(lambda lo, hi: kernel(gyr, acc, mag, dt, starts, q0, rows, soa, lo, hi), len(params), LANES)
            return [soa[starts[j]:starts[j + 1]].transpose(2, 0, 1) for j in range(len(sensors))]
        out = np.empty((len(params), int(starts[-1]), 4))
        self.kernel(gyr, acc, mag, dt, starts, q0, rows, out)
        return [out[:, starts[j]:starts[j + 1]] for j in range(len(sensors))]
