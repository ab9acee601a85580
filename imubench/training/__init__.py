"""Training of imubench's learned estimators (``imubench train``).

- :mod:`.data`: trials -> training tensors (windows for Models A/B/C, sequences for the GRU),
  the validation split by trial, randomised synthetic training trials.
- :mod:`.config`: :class:`TrainConfig`, the settings of a run (and which may change on resume).
- :mod:`.tasks`: how each network family's batches are drawn and its loss computed.
- :mod:`.trainer`: :func:`train`, the seeded, resumable loop.
- :mod:`.outputs`: what a run writes (best/last checkpoints, CSV log, PNG curve) and shows.
- :mod:`.lr_finder`: the learning-rate range test (Smith's cyclical-LR finder) with its plot.
- :mod:`.memory`: glibc allocator tuning for CPU training (``--malloc-tuning``; speed only).
- :mod:`.curves`: learning curves (validation error against examples seen) from logs and checkpoints.

Which models exist, and each one's network, estimator, window or sequence training and default
batch size and gradient clip, is declared in :mod:`imubench.estimators.learned.declarations`.
"""
from __future__ import annotations

__all__ = ["TrainConfig", "train", "find_lr"]


def __getattr__(name: str):  # lazy: importing imubench.training must not import torch
    if name in ("TrainConfig", "train"):
        from . import trainer
        return getattr(trainer, name)
    if name == "find_lr":
        from .lr_finder import find_lr
        return find_lr
    raise AttributeError(name)
