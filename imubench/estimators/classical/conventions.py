"""Reference libraries' conventions, converted to imubench's in this one module.

imubench: Hamilton product, ``w, x, y, z``, rotation sensor -> ENU earth frame; gyroscope
rad/s, accelerometer m/s² specific force (up at rest), magnetometer µT; the update with
sample ``k`` produces output ``k`` (sample 0 included).

What the references do (and what the adapters below undo):

- ``ahrs`` 0.4 (Madgwick, Mahony): Hamilton, ``w, x, y, z``, sensor -> earth, like imubench.
  Its batch runs set ``Q[0] = q0`` and update from sample 1; the adapters call the
  per-sample ``updateIMU``/``updateMARG`` from sample 0 instead. Madgwick 9D works in NWU
  (reference ``b = (b_x, 0, b_z)``) but its batch run initialises from
  ``ecompass(frame='NED')`` (a 180°-about-x mismatch; the adapters pass ``q0`` themselves);
  Mahony 9D works in ENU; 6D is z-up with any heading. Both skip the whole update (also the
  accelerometer correction) when the gyroscope sample is exactly zero.
- ``ahrs.filters.Complementary``: ZYX Euler angles (roll, pitch, yaw) of sensor -> z-up;
  it adds body rates to Euler angles (only valid near level), 6D yaw frozen at its start.
- ``vqf`` 2.x: Hamilton, ``w, x, y, z``, sensor -> ENU (9D; 6D heading arbitrary); one
  fixed sampling period ``Ts``.
- BROAD's example code (``dlaidig/broad``, ``example_code``): Madgwick's C code of
  Madgwick's and Mahony's filters in float32, NWU; initial state ``quatFromAccMag(acc[0],
  mag[0])``; output ``(1/√2, 0, 0, 1/√2) ⊗ q`` to reach ENU.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ...core import quat as Q

__all__ = [
    "Q_NWU_TO_ENU", "nwu_to_enu", "enu_to_nwu", "ahrs_madgwick", "ahrs_mahony", "ahrs_complementary",
    "vqf_online", "vqf_offline", "broad_initial_quat",
]

#: earth-frame change NWU -> ENU: +90° about the vertical (north x -> y)
Q_NWU_TO_ENU = np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])


def nwu_to_enu(q: np.ndarray) -> np.ndarray:
    """Sensor -> NWU quaternions (..., 4) to sensor -> ENU."""
    return Q.mul(Q_NWU_TO_ENU, q)


def enu_to_nwu(q: np.ndarray) -> np.ndarray:
    """Sensor -> ENU quaternions (..., 4) to sensor -> NWU."""
    return Q.mul(Q.conj(Q_NWU_TO_ENU), q)


def _dt_array(dt: np.ndarray | float, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(dt, dtype=float), (n,))


def ahrs_madgwick(gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray | None, dt: np.ndarray | float,
                  q0: np.ndarray, beta: float) -> np.ndarray:
    """``ahrs.filters.Madgwick`` per sample from ``q0`` (sensor -> ENU): (N, 4) sensor -> ENU.

    gyr rad/s, acc m/s², mag µT (or None: 6D), dt s (scalar or (N,)), beta rad/s."""
    from ahrs.filters import Madgwick

    n = len(gyr)
    dts = _dt_array(dt, n)
    f = Madgwick(gain=beta, frequency=1.0 / float(dts[0]))
    out = np.empty((n, 4))
    if mag is None:
        q = np.asarray(q0, float)
        for k in range(n):
            q = f.updateIMU(q, gyr[k], acc[k], dt=float(dts[k]))
            out[k] = q
        return out
    q = enu_to_nwu(np.asarray(q0, float))
    for k in range(n):
        q = f.updateMARG(q, gyr[k], acc[k], mag[k], dt=float(dts[k]))
        out[k] = q
    return nwu_to_enu(out)


def ahrs_mahony(gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray | None, dt: np.ndarray | float,
                q0: np.ndarray, kp: float, ki: float) -> np.ndarray:
    """``ahrs.filters.Mahony`` per sample from ``q0`` (sensor -> ENU; bias 0): (N, 4) sensor -> ENU.

    kp 1/s, ki 1/s²; its 9D update is ENU already."""
    from ahrs.filters import Mahony

    n = len(gyr)
    dts = _dt_array(dt, n)
    f = Mahony(k_P=kp, k_I=ki, frequency=1.0 / float(dts[0]))
    out = np.empty((n, 4))
    q = np.asarray(q0, float)
    for k in range(n):
        if mag is None:
            q = f.updateIMU(q, gyr[k], acc[k], dt=float(dts[k]))
        else:
            q = f.updateMARG(q, gyr[k], acc[k], mag[k], dt=float(dts[k]))
        out[k] = q
    return out


def ahrs_complementary(gyr: np.ndarray, acc: np.ndarray, fs: float, gain: float) -> np.ndarray:
    """``ahrs.filters.Complementary`` (6D) as published: (N, 4) sensor -> z-up frame (yaw 0)."""
    from ahrs.filters import Complementary

    f = Complementary(gyr=np.array(gyr, dtype=float), acc=np.array(acc, dtype=float),
                      frequency=float(fs), gain=float(gain))
    return np.asarray(f.Q, dtype=float)


def _vqf_arrays(gyr, acc, mag):
    c = lambda a: None if a is None else np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    return c(gyr), c(acc), c(mag)


def vqf_online(gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray | None, ts: float,
               params: Mapping[str, Any]) -> np.ndarray:
    """``vqf.VQF`` (C++), causal: (N, 4) sensor -> ENU (quat9D with mag, else quat6D).

    ts: sampling period, s; params: VQF parameter names (``tauAcc`` s, ...)."""
    from vqf import VQF

    gyr, acc, mag = _vqf_arrays(gyr, acc, mag)
    res = VQF(float(ts), **dict(params)).updateBatch(gyr, acc, mag)
    return np.asarray(res["quat9D" if mag is not None else "quat6D"], dtype=float)


def vqf_offline(gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray | None, ts: float,
                params: Mapping[str, Any]) -> np.ndarray:
    """``vqf.offlineVQF`` (forward-backward, acausal): (N, 4) sensor -> ENU."""
    from vqf import offlineVQF

    gyr, acc, mag = _vqf_arrays(gyr, acc, mag)
    res = offlineVQF(gyr, acc, mag, float(ts), dict(params))
    return np.asarray(res["quat9D" if mag is not None else "quat6D"], dtype=float)


def broad_initial_quat(acc0: np.ndarray, mag0: np.ndarray) -> np.ndarray:
    """The initial state of BROAD's example code, as a sensor -> ENU ``q0`` for imubench.

    BROAD's ``quatFromAccMag`` stacks the earth axes (south-ish x, y, up z) in sensor
    coordinates as *columns* and converts that matrix to a quaternion, which it sets as
    the state of the NWU filters; imubench's ENU filters start from ``(1/√2,0,0,1/√2) ⊗``
    that state, which is exactly BROAD's state in ENU (the filters are equivariant under
    earth-frame rotations about the vertical).
    """
    z = np.asarray(acc0, float)
    x = np.cross(np.cross(z, -np.asarray(mag0, float)), z)
    y = np.cross(z, x)
    R = np.column_stack([x / np.linalg.norm(x), y / np.linalg.norm(y), z / np.linalg.norm(z)])
    q = np.array([
        np.sqrt((1 + R[0, 0] + R[1, 1] + R[2, 2]) / 4),
        np.copysign(np.sqrt((1 + R[0, 0] - R[1, 1] - R[2, 2]) / 4), R[2, 1] - R[1, 2]),
        np.copysign(np.sqrt((1 - R[0, 0] + R[1, 1] - R[2, 2]) / 4), R[0, 2] - R[2, 0]),
        np.copysign(np.sqrt((1 - R[0, 0] - R[1, 1] + R[2, 2]) / 4), R[1, 0] - R[0, 1]),
    ])
    return nwu_to_enu(q)
