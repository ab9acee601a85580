"""The attitude losses of the paper (Section 4.1) in torch.

Every loss takes ``q`` (estimate) and ``p`` (reference), unit quaternions ``(B, 4)``
``w, x, y, z``, and returns the batch mean (a scalar). ``e = q ⊗ p*`` is the error quaternion.
Because ``q`` and ``-q`` are the same attitude (and the yaw-free output layer may return either),
each loss is made sign-invariant where the paper's formula is not, and every ``acos``/``sqrt``
is guarded so that gradients stay finite at zero and at 180° error:

=========  ===================================  ==========================================
name       per-sample value                     guard / sign handling
=========  ===================================  ==========================================
qip        ``1 - |q·p|``                        —
qipa       ``acos|q·p|`` (rad)                  ``|q·p|`` clamped to ``[0, 1-ε_a]``
qme        ``2·‖imag(e)‖₁``                     sign-invariant as written
qmea       ``2·acos|e_w|`` (rad)                ``|e_w|`` clamped to ``[0, 1-ε_a]``
qmeant     ``1 - |e_w|``                        —
incl       ``1 - √(e_w² + e_z²)``               radicand clamped to ``≥ ε_s``
qsgd       ``|1 - |e_w||``                      —
qsgd2      ``√(1 - |e_w|)``                     radicand clamped to ``≥ ε_s``
qipmse     ``min(‖q - p‖², ‖q + p‖²)``           sign handled by the min
=========  ===================================  ==========================================

``qipmse``: the paper writes ``QIP(p - q, q - p)``, which equals ``-‖p - q‖²``; the loss is its
negative, the squared Euclidean distance (Brotchie et al.'s MSE term), taken to the nearer of
``±p``. ε_a = 1e-7, ε_s = 1e-6: the clamped acos losses (qipa, qmea) have zero gradient below
about 0.05° of error, where ``acos``'s slope would otherwise be infinite.
"""
from __future__ import annotations

from collections.abc import Callable

import torch

from . import tquat

__all__ = ["LOSSES", "get_loss", "ACOS_EPS", "SQRT_EPS"]

ACOS_EPS = 1e-7   # acos argument clamped to [0, 1 - ACOS_EPS] (1 - 1e-7 is representable in float32)
SQRT_EPS = 1e-6   # sqrt radicands clamped to >= SQRT_EPS

LossFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def _ew(q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    return tquat.error_quat(q, p)


def qip(q, p):
    return (1.0 - (q * p).sum(-1).abs()).mean()


def qipa(q, p):
    return torch.acos((q * p).sum(-1).abs().clamp(0.0, 1.0 - ACOS_EPS)).mean()


def qme(q, p):
    return (2.0 * _ew(q, p)[..., 1:].abs().sum(-1)).mean()


def qmea(q, p):
    return (2.0 * torch.acos(_ew(q, p)[..., 0].abs().clamp(0.0, 1.0 - ACOS_EPS))).mean()


def qmeant(q, p):
    return (1.0 - _ew(q, p)[..., 0].abs()).mean()


def incl(q, p):
    e = _ew(q, p)
    return (1.0 - torch.sqrt((e[..., 0] ** 2 + e[..., 3] ** 2).clamp_min(SQRT_EPS))).mean()


def qsgd(q, p):
    return (1.0 - _ew(q, p)[..., 0].abs()).abs().mean()


def qsgd2(q, p):
    return torch.sqrt((1.0 - _ew(q, p)[..., 0].abs()).clamp_min(SQRT_EPS)).mean()


def qipmse(q, p):
    d_minus = ((q - p) ** 2).sum(-1)
    d_plus = ((q + p) ** 2).sum(-1)
    return torch.minimum(d_minus, d_plus).mean()


LOSSES: dict[str, LossFn] = {
    "qip": qip, "qipa": qipa, "qme": qme, "qmea": qmea, "qmeant": qmeant,
    "incl": incl, "qsgd": qsgd, "qsgd2": qsgd2, "qipmse": qipmse,
}


def get_loss(name: str) -> LossFn:
    """The loss registered under ``name`` (case-insensitive); unknown names list the valid ones."""
    key = name.strip().lower().replace("-", "").replace("_", "")
    if key not in LOSSES:
        raise ValueError(f"unknown loss '{name}'; losses: {', '.join(LOSSES)}")
    return LOSSES[key]
