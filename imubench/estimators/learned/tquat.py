"""Quaternion maths in torch: the differentiable twin of :mod:`imubench.core.quat`.

Same conventions: Hamilton product, scalar first ``(w, x, y, z)``, ``q`` rotates sensor ->
earth (ENU, z up). Tensors have shape ``(..., 4)``; every function broadcasts over the leading
axes and is differentiable everywhere it is finite (the yaw removal is guarded at gimbal lock).
"""
from __future__ import annotations

import torch

__all__ = ["mul", "conj", "normalize", "remove_heading", "error_quat", "inclination_angle", "total_angle"]


def mul(p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``p ⊗ q`` (..., 4)."""
    pw, px, py, pz = p.unbind(-1)
    qw, qx, qy, qz = q.unbind(-1)
    return torch.stack([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ], dim=-1)


def conj(q: torch.Tensor) -> torch.Tensor:
    """Conjugate ``(w, -x, -y, -z)``: the inverse of a unit quaternion."""
    return q * q.new_tensor([1.0, -1.0, -1.0, -1.0])


def normalize(q: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Unit norm ``q / max(|q|, eps)`` (a zero output stays finite, so gradients do too)."""
    return q / q.norm(dim=-1, keepdim=True).clamp_min(eps)


def remove_heading(q: torch.Tensor, eps: float = 1e-9) -> torch.Tensor:
    """Set the ZYX-Euler yaw to zero: ``Rz(-yaw) ⊗ q`` for unit ``q`` (the authors' ``AttLayer``).

    ``yaw = atan2(b, a)`` with ``a = 1 - 2(y² + z²)``, ``b = 2(wz + xy)``; the half-angle
    rotation ``(cos yaw/2, 0, 0, sin yaw/2)`` is built without trigonometry as the normalised
    ``(r + a, b)`` (or ``(b, r - a)`` when ``a < 0``; the two differ only in sign, which is the
    same rotation), ``r = √(a² + b² + eps)``. Equal to rebuilding the quaternion from roll and
    pitch with yaw 0, but without ``asin`` (whose gradient is infinite at pitch ±90°).
    """
    w, x, y, z = q.unbind(-1)
    a = 1.0 - 2.0 * (y * y + z * z)
    b = 2.0 * (w * z + x * y)
    r = torch.sqrt(a * a + b * b + eps)
    pos = a >= 0
    c = torch.where(pos, r + a, b)
    s = torch.where(pos, b, r - a)
    n = torch.sqrt(c * c + s * s).clamp_min(eps)
    c, s = c / n, s / n
    zero = torch.zeros_like(c)
    return mul(torch.stack([c, zero, zero, -s], dim=-1), q)


def from_gravity(g: torch.Tensor) -> torch.Tensor:
    """Yaw-free (ZYX yaw = 0) unit quaternions (..., 4), sensor -> earth, whose sensor-frame up
    direction is ``g`` (..., 3) of any length: roll ``atan2(g_y, g_z)``, pitch
    ``atan2(-g_x, hypot(g_y, g_z))``, ``q = q_y(pitch) ⊗ q_x(roll)``."""
    roll = torch.atan2(g[..., 1], g[..., 2])
    pitch = torch.atan2(-g[..., 0], torch.sqrt(g[..., 1] ** 2 + g[..., 2] ** 2 + 1e-30))
    cr, sr, cp, sp = torch.cos(roll / 2), torch.sin(roll / 2), torch.cos(pitch / 2), torch.sin(pitch / 2)
    return torch.stack([cp * cr, cp * sr, sp * cr, -sp * sr], dim=-1)


def error_quat(q_est: torch.Tensor, q_ref: torch.Tensor) -> torch.Tensor:
    """Earth-frame error ``q_est ⊗ q_ref*`` (as :func:`imubench.core.metrics.error_quat`)."""
    return mul(q_est, conj(q_ref))


def inclination_angle(q_est: torch.Tensor, q_ref: torch.Tensor) -> torch.Tensor:
    """Inclination error ``2·acos√(e_w² + e_z²)`` (rad); for metrics, not for gradients."""
    e = error_quat(q_est, q_ref)
    return 2.0 * torch.acos(torch.sqrt(e[..., 0] ** 2 + e[..., 3] ** 2).clamp(0.0, 1.0))


def total_angle(q_est: torch.Tensor, q_ref: torch.Tensor) -> torch.Tensor:
    """Total rotation error ``2·acos|e_w|`` (rad); for metrics, not for gradients."""
    e = error_quat(q_est, q_ref)
    return 2.0 * torch.acos(e[..., 0].abs().clamp(0.0, 1.0))
