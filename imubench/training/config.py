"""The settings of a training run: :class:`TrainConfig` (stored in every checkpoint's metadata)."""
from __future__ import annotations

import hashlib
import json
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any

from ..core.plugins import load_plugins
from ..estimators.learned.declarations import LearnedModel, learned_model
from ..estimators.learned.losses import get_loss

__all__ = ["TrainConfig", "RESUMABLE_CHANGES"]

#: config fields that may change between a run and its resumption
RESUMABLE_CHANGES = {"epochs", "resume", "threads", "progress", "out", "lr_find", "command", "malloc_tuning"}


@dataclass
class TrainConfig:
    """Everything that defines a training run (stored in the checkpoint's metadata)."""

    model: str
    datasets: list[str]
    out: str
    data_root: str | None = None
    trials: str | None = None            # glob on trial names (comma-separated alternatives)
    exclude: list[str] | None = None     # globs on trial keys "dataset/name" to leave out entirely
    dataset_options: dict[str, dict[str, Any]] = field(default_factory=dict)   # --dataset-option, per dataset
    epochs: int = 50
    loss: str = "qme"
    batch_size: int | None = None        # windows (A/B/C) or sequences (GRU); None: the model's (500 / 32)
    lr: float = 0.00156
    lr_schedule: str = "constant"        # "constant" (paper) or "cosine" (per epoch, to lr/100)
    weight_decay: float = 0.0
    grad_clip: float | None = None       # max gradient norm; None: the model's (off for A/B/C, 1.0 for the GRU)
    device: str = "cpu"
    seed: int = 0
    threads: int = 1
    val_fraction: float = 0.2
    val_trials: list[str] | None = None  # explicit validation keys "dataset/name"
    stride: int = 2                      # samples between training-window targets
    windows_per_epoch: int = 0           # 0: every window at `stride`; else a fresh random subset per epoch
    val_stride: int = 10                 # inference stride for validation (slerp in between)
    seq_len: int = 400                   # GRU: samples per training sequence
    tbptt: int = 0                       # GRU: truncate backprop every this many samples (0: full sequence)
    warmup: int = 0                      # GRU: samples at the start of each sequence left out of the loss
    init_from_reference: bool = False    # grucf: start each training sequence at its reference attitude
    burn_in: bool = False                # grucf: start each sequence from the state the current weights reach before it
    sequences_per_epoch: int = 0         # GRU: 0 -> (training samples) // seq_len
    synthetic: int = 0                   # extra randomised synthetic training trials
    augment_rotation: float = 0.0        # window's (A/B/C) / sequence's (GRU) sensor turned randomly by <= this (deg)
    net: dict[str, Any] = field(default_factory=dict)   # network constructor overrides (widths)
    resume: bool = False
    progress: bool = True
    lr_find: bool = False
    command: str = ""                    # the command line that started the run (for the record)
    malloc_tuning: bool = True           # keep freed memory in the process (glibc mallopt); speed only, same numbers
    plugins: list[str] = field(default_factory=list)   # files/modules imported first (they may declare the model)

    def __post_init__(self) -> None:
        self.model = self.model.strip().lower()
        if self.plugins:
            self.plugins = load_plugins(self.plugins)     # resolved: absolute file paths, module names
        learned_model(self.model)   # declared (ValueError listing the models otherwise)
        get_loss(self.loss)
        if self.lr_schedule not in ("constant", "cosine"):
            raise ValueError(f"lr_schedule must be 'constant' or 'cosine', got {self.lr_schedule!r}")
        if self.epochs < 1:
            raise ValueError("epochs must be >= 1")
        if not 0.0 <= self.augment_rotation <= 180.0:
            raise ValueError(f"augment_rotation must be in [0, 180] degrees, got {self.augment_rotation}")
        if self.augment_rotation and self.burn_in:
            raise ValueError("augment_rotation excludes burn_in (the burn-in state is that of the unturned sensor)")
        if self.burn_in and (self.spec.advance is None or self.init_from_reference):
            raise ValueError("burn_in is for a model declared with `advance` (grucf, the derotated gru), "
                             "and excludes init_from_reference")

    @property
    def spec(self) -> LearnedModel:
        """The model's declaration (:mod:`~imubench.estimators.learned.declarations`)."""
        return learned_model(self.model)

    @property
    def is_sequence(self) -> bool:
        return self.spec.is_sequence

    @property
    def effective_batch_size(self) -> int:
        return int(self.batch_size or self.spec.default_batch_size)

    @property
    def effective_grad_clip(self) -> float:
        return self.spec.default_grad_clip if self.grad_clip is None else float(self.grad_clip)

    def fingerprint(self) -> str:
        """Hash of the settings a resumed run must share with the original. Fields at their default
        value are left out, so an option added later (with a default) does not orphan older runs."""
        defaults = {f.name: f.default if f.default is not MISSING else f.default_factory()
                    for f in fields(self) if f.default is not MISSING or f.default_factory is not MISSING}
        d = {k: v for k, v in asdict(self).items()
             if k not in RESUMABLE_CHANGES and (k not in defaults or v != defaults[k])}
        if self.lr_schedule == "cosine":
            d["epochs"] = self.epochs
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]
