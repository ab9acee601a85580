"""Quaternion maths, vectorised over leading axes (numpy only).

Convention everywhere in imubench: Hamilton product, scalar first ``(w, x, y, z)``, and a
quaternion ``q`` describes the rotation *sensor -> reference*: a vector given in sensor
coordinates ``v_s`` has reference coordinates ``v_r = q ⊗ (0, v_s) ⊗ q*``. Arrays have
shape ``(..., 4)`` for quaternions and ``(..., 3)`` for vectors.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "mul", "conj", "inv", "normalize", "rotate", "from_matrix", "to_matrix",
    "from_axis_angle", "to_axis_angle", "exp_rotvec", "integrate_gyro", "heading",
    "from_heading", "remove_heading", "from_two_vectors", "tilt_from_acc", "slerp", "identity", "scan_mul",
]

#: earth frame up axis (z up)
UP = np.array([0.0, 0.0, 1.0])


def identity(n: int | None = None) -> np.ndarray:
    """Identity quaternion, shape (4,) or (n, 4)."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    return q if n is None else np.tile(q, (n, 1))


def mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` (broadcasting over leading axes)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ], axis=-1)


def conj(q: np.ndarray) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)``; the inverse of a unit quaternion."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def inv(q: np.ndarray) -> np.ndarray:
    """Inverse ``q* / |q|²`` (for any non-zero quaternion)."""
    q = np.asarray(q, dtype=float)
    return conj(q) / np.sum(q * q, axis=-1, keepdims=True)


def normalize(q: np.ndarray) -> np.ndarray:
    """Scale to unit norm; zero-norm rows become NaN (never a silent identity)."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, q / n, np.nan)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors: ``q ⊗ (0, v) ⊗ q*`` for unit ``q``; sensor -> reference coordinates."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``R`` (..., 3, 3) with ``v_r = R @ v_s`` for unit ``q``."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)


def from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w >= 0) from rotation matrices (..., 3, 3) (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    r01, r02, r10, r12, r20, r21 = (R[..., i, j] for i, j in ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)))
    cand = np.stack([
        np.stack([1 + tr, r21 - r12, r02 - r20, r10 - r01], -1),
        np.stack([r21 - r12, 1 + m00 - m11 - m22, r01 + r10, r02 + r20], -1),
        np.stack([r02 - r20, r01 + r10, 1 - m00 + m11 - m22, r12 + r21], -1),
        np.stack([r10 - r01, r02 + r20, r12 + r21, 1 - m00 - m11 + m22], -1),
    ], axis=-2)
    best = np.argmax(np.stack([tr, m00, m11, m22], -1), axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    q = normalize(q)
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` (rad) about the unit ``axis``."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)[..., None]
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=-1)


def to_axis_angle(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis (..., 3) and angle (..., rad, in [0, pi]) of unit quaternions; axis x for identity."""
    q = np.asarray(q, dtype=float)
    q = q * np.where(q[..., :1] < 0, -1.0, 1.0)
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(s[..., None] > 1e-15, q[..., 1:] / s[..., None], np.array([1.0, 0.0, 0.0]))
    return axis, angle


def exp_rotvec(rv: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation vector ``rv`` (..., 3, rad): ``exp(rv / 2)``; exact for small angles."""
    rv = np.asarray(rv, dtype=float)
    angle = np.linalg.norm(rv, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(x)/x with a series near zero
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 0, angle, 1.0), 0.5 - angle**2 / 48.0)
    return np.concatenate([np.cos(half), k * rv], axis=-1)


def scan_mul(q: np.ndarray) -> np.ndarray:
    """Cumulative Hamilton product ``out[k] = q[0] ⊗ q[1] ⊗ … ⊗ q[k]`` for (N, 4) arrays.

    A log-depth (Hillis–Steele) scan: ``ceil(log2 N)`` vectorised products instead of an
    N-step Python loop; renormalised at each level.
    """
    out = np.array(q, dtype=float, copy=True)
    n = len(out)
    step = 1
    while step < n:
        out[step:] = normalize(mul(out[:-step], out[step:]))
        step *= 2
    return out


def integrate_gyro(q0: np.ndarray, gyr: np.ndarray, dt: np.ndarray | float) -> np.ndarray:
    """Strapdown integration of body rates.

    ``q[k] = q[k-1] ⊗ exp(gyr[k]·dt[k]/2)`` with ``q[0] = q0``: ``gyr[k]`` (rad/s, sensor
    frame) is the rate over the interval ending at sample ``k``; ``dt`` (s) scalar or (N,).
    Returns (N, 4) sensor -> reference quaternions.
    """
    gyr = np.asarray(gyr, dtype=float)
    dt = np.broadcast_to(np.asarray(dt, dtype=float), (len(gyr),))
    steps = exp_rotvec(gyr * dt[:, None])
    steps[0] = np.asarray(q0, dtype=float)
    return scan_mul(steps)


def heading(q: np.ndarray) -> np.ndarray:
    """Heading (yaw, rad) of the ZYX Euler decomposition ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def from_heading(yaw: np.ndarray) -> np.ndarray:
    """Rotation by ``yaw`` (rad) about the reference z axis (up)."""
    yaw = np.asarray(yaw, dtype=float)
    zeros = np.zeros_like(yaw)
    return np.stack([np.cos(yaw / 2), zeros, zeros, np.sin(yaw / 2)], axis=-1)


def remove_heading(q: np.ndarray) -> np.ndarray:
    """Set the ZYX-Euler yaw to zero: ``Rz(-yaw) ⊗ q`` (keeps roll and pitch)."""
    return mul(from_heading(-heading(q)), q)


def from_two_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest-arc unit quaternion rotating direction ``a`` onto direction ``b`` (..., 3)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    d = np.sum(a * b, axis=-1, keepdims=True)
    c = np.cross(a, b)
    q = np.concatenate([1.0 + d, c], axis=-1)
    # antiparallel: rotate by pi about any axis orthogonal to a
    anti = (1.0 + d[..., 0]) < 1e-12
    if np.any(anti):
        ortho = np.cross(a, np.array([1.0, 0.0, 0.0]))
        small = np.linalg.norm(ortho, axis=-1) < 1e-6
        ortho = np.where(small[..., None], np.cross(a, np.array([0.0, 1.0, 0.0])), ortho)
        q = np.where(anti[..., None], np.concatenate([np.zeros_like(d), ortho], axis=-1), q)
    return normalize(q)


def tilt_from_acc(acc: np.ndarray) -> np.ndarray:
    """Sensor -> earth quaternions (..., 4) that turn the measured specific force (m/s², sensor
    frame) onto earth's up axis; the heading is that of the shortest arc (arbitrary)."""
    return from_two_vectors(acc, np.broadcast_to(UP, np.shape(acc)))


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation between unit quaternions, ``u`` in [0, 1] (shortest path)."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    u = np.asarray(u, dtype=float)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(s > 1e-9, np.sin((1 - u) * theta) / np.where(s > 0, s, 1), 1 - u)
        b = np.where(s > 1e-9, np.sin(u * theta) / np.where(s > 0, s, 1), u)
    return normalize(a * q0 + b * q1)
