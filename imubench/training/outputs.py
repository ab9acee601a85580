"""What a training run writes and shows, in its output folder ``out``.

- ``best.pt``: the checkpoint of the best validation epoch (the deliverable); ``last.pt``: weights,
  optimizer state and history after the latest epoch (for ``--resume``): :class:`RunFolder`.
- ``log.csv`` (one row per epoch) and ``curve.png`` (training loss and validation error).
- ``lr_find.csv`` / ``lr_find.png`` with ``--lr-find``.
- :class:`Progress`: the live progress bar; :func:`export` copies a checked ``best.pt``.
"""
from __future__ import annotations

import csv
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from ..estimators.learned.checkpoint import CheckpointError, read_checkpoint, save_checkpoint
from .lr_finder import plot_lr_find

__all__ = ["RunFolder", "Progress", "write_log", "plot_curve", "export"]


class RunFolder:
    """The output folder of one run: its checkpoints, log, curve and learning-rate test."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.best, self.last = self.out / "best.pt", self.out / "last.pt"

    def resume_state(self, fingerprint: str) -> dict[str, Any] | None:
        """``last.pt``'s contents (weights, optimizer, history) when it exists, None otherwise;
        :class:`CheckpointError` when it was written by a run with another fingerprint."""
        if not self.last.is_file():
            return None
        state = read_checkpoint(self.last)
        if state["metadata"].get("fingerprint") != fingerprint:
            raise CheckpointError(f"{self.last}: was written by a run with other settings (fingerprint "
                                  f"{state['metadata'].get('fingerprint')} != {fingerprint}); "
                                  f"use another --out or the original settings")
        return state

    def save_epoch(self, net: torch.nn.Module, opt: torch.optim.Optimizer, meta: dict[str, Any],
                   history: list[dict[str, Any]], best_meta: dict[str, Any] | None, title: str) -> None:
        """After an epoch: ``best.pt`` (when ``best_meta`` is given: it improved), ``last.pt``,
        ``log.csv`` and ``curve.png``."""
        if best_meta is not None:
            save_checkpoint(self.best, net, best_meta)
        save_checkpoint(self.last, net, dict(meta, val_incl_deg=history[-1]["val_incl_deg"]),
                        extra={"optimizer": opt.state_dict(), "history": json.dumps(history)})
        write_log(self.out / "log.csv", history)
        plot_curve(self.out / "curve.png", history, title)

    def best_metadata(self) -> dict[str, Any]:
        """``best.pt``'s metadata, {} before any epoch finished."""
        return read_checkpoint(self.best)["metadata"] if self.best.is_file() else {}

    def write_lr_find(self, res: dict[str, Any], title: str) -> None:
        """``lr_find.csv`` (learning rate, smoothed loss) and ``lr_find.png``."""
        with open(self.out / "lr_find.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["lr", "smoothed_loss"])
            w.writerows(zip(res["lr"], res["loss"], strict=True))
        plot_lr_find(res, self.out / "lr_find.png", title)


def write_log(path: Path, history: list[dict[str, Any]]) -> None:
    """``log.csv``: epoch, training loss, validation inclination RMSE (deg), lr, seconds, best, examples
    seen so far (windows for Models A/B/C, samples for the GRUs) and the epoch's CPU seconds."""
    fields = ["epoch", "train_loss", "val_incl_deg", "lr", "seconds", "best", "seen", "cpu_seconds"]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for row in history:
            w.writerow(row)


def plot_curve(path: Path, history: list[dict[str, Any]], title: str) -> None:
    """``curve.png``: training loss (log scale) and validation inclination RMSE per epoch."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(ep, [h["train_loss"] for h in history], "o-", color="tab:blue", label="training loss")
    ax.set_xlabel("epoch")
    ax.set_ylabel("training loss", color="tab:blue")
    ax.set_yscale("log")
    vals = [h["val_incl_deg"] for h in history]
    if any(v == v for v in vals):
        ax2 = ax.twinx()
        ax2.plot(ep, vals, "s-", color="tab:red", label="validation inclination RMSE")
        ax2.set_ylabel("validation inclination RMSE (deg)", color="tab:red")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


class Progress:
    """A rich progress bar (epoch, batch, loss, validation error, ETA); silent when disabled."""

    def __init__(self, enabled: bool, epochs: int, first: int, n_batches: int, log: Callable[[str], None]):
        self.enabled, self._log = enabled, log
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )
        self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                            TextColumn("loss {task.fields[loss]}"), TextColumn("val {task.fields[val]}"),
                            TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=Console(stderr=True))
        self.bar.start()
        self.run = self.bar.add_task("epochs", total=epochs, completed=first, loss="-", val="-")
        self.epoch = self.bar.add_task("epoch", total=n_batches, loss="-", val="-")

    def start_epoch(self, epoch: int, epochs: int) -> None:
        if self.enabled:
            self.bar.reset(self.epoch, description=f"epoch {epoch + 1}/{epochs}")

    def batch(self, loss: float) -> None:
        if self.enabled:
            self.bar.update(self.epoch, advance=1, loss=f"{loss:.4g}")

    def end_epoch(self, loss: float, val: float) -> None:
        if self.enabled:
            v = f"{val:.3f}°" if val == val else "-"
            self.bar.update(self.run, advance=1, loss=f"{loss:.4g}", val=v)
            self.bar.update(self.epoch, val=v)

    def log(self, msg: str) -> None:
        """Print above the live bar (or through ``log`` when the bar is off)."""
        if self.enabled:
            self.bar.console.print(msg, highlight=False, soft_wrap=True)
        else:
            self._log(msg)

    def close(self) -> None:
        if self.enabled:
            self.bar.stop()


def export(best: str | Path, dest: str | Path) -> Path:
    """Copy a ``best.pt`` to ``dest`` after checking it loads (used to ship weights)."""
    read_checkpoint(best)
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(best, dest)
    return dest
