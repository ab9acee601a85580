"""Re-run the training recorded in a checkpoint and compare the result with it.

Every option of a training run is stored in its checkpoint (``metadata["training"]``), so the
run can be repeated without retyping the command: :func:`reproduce` rebuilds the
:class:`~.trainer.TrainConfig` from it (only the output folder, and where asked the data root
and device, change), trains, and compares the new ``best.pt`` with the original: validation
error (degrees), best epoch, trial lists and whether the weights are bit-identical (expected
with the same thread count, CPU type and library versions; otherwise the validation error
should agree within noise).
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..estimators.learned.checkpoint import CheckpointError, read_checkpoint
from .trainer import TrainConfig, train

__all__ = ["reproduce", "recorded_config"]


def recorded_config(checkpoint: str | os.PathLike, out: str | os.PathLike, data_root: str | None = None,
                    device: str | None = None) -> TrainConfig:
    """The :class:`TrainConfig` stored in ``checkpoint``, writing to ``out`` (and reading ``data_root``)."""
    meta = read_checkpoint(checkpoint)["metadata"]
    recorded = dict(meta.get("training") or {})
    if not recorded.get("model"):
        raise CheckpointError(f"{checkpoint}: no training options recorded (metadata['training'] is empty)")
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(recorded) - known)
    if unknown:
        raise CheckpointError(f"{checkpoint}: training options this imubench does not know: {', '.join(unknown)}")
    recorded.update(out=str(out), resume=False, progress=False, lr_find=False,
                    command=f"reproduce {Path(checkpoint).name}: {recorded.get('command', '')}")
    if data_root is not None:
        recorded["data_root"] = str(data_root)
    elif recorded.get("data_root") and not Path(recorded["data_root"]).is_dir():
        recorded["data_root"] = None   # recorded on another machine: resolve as usual ($IMUBENCH_DATA, datasets.toml)
    if device is not None:
        recorded["device"] = device
    return TrainConfig(**recorded)


def reproduce(checkpoint: str | os.PathLike, out: str | os.PathLike, data_root: str | None = None,
              device: str | None = None, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Train again with the options recorded in ``checkpoint``; returns the comparison:
    ``original_val_deg``, ``reproduced_val_deg``, ``difference_deg``, ``identical_weights``,
    ``same_trials``, best epochs, ``best`` (the new checkpoint) and ``training_seconds``."""
    original = read_checkpoint(checkpoint)
    cfg = recorded_config(checkpoint, out, data_root, device)
    result = train(cfg, log=log)
    new = read_checkpoint(result["best"])
    om, nm = original["metadata"], new["metadata"]
    return {
        "checkpoint": str(checkpoint), "best": result["best"], "model": cfg.model,
        "original_val_deg": float(om["val_incl_deg"]), "reproduced_val_deg": float(nm["val_incl_deg"]),
        "difference_deg": float(nm["val_incl_deg"]) - float(om["val_incl_deg"]),
        "original_best_epoch": om.get("best_epoch"), "reproduced_best_epoch": nm.get("best_epoch"),
        "identical_weights": original["weights_sha256"] == new["weights_sha256"],
        "same_trials": (om["train_trials"], om["val_trials"]) == (nm["train_trials"], nm["val_trials"]),
        "original_code": om.get("code_version"), "reproduced_code": nm.get("code_version"),
        "training_seconds": result["training_seconds"],
    }
