"""Learning curves: validation error against the training examples seen, for several runs.

A run's ``log.csv`` (written by ``imubench train``) has one row per epoch with ``seen`` (training
windows for Models A/B/C, training samples for the GRUs, cumulative) and ``val_incl_deg``; a
checkpoint without its log (such as a shipped ``.pt``) gives one point: its best epoch times the
examples per epoch recorded in ``metadata["training"]``.
"""
from __future__ import annotations

import csv
import os
from pathlib import Path

from ..estimators.learned.checkpoint import read_checkpoint
from ..estimators.learned.declarations import learned_model

__all__ = ["read_curve", "checkpoint_point", "plot_learning_curves"]


def read_curve(log_csv: str | os.PathLike) -> list[tuple[int, float, float]]:
    """``(seen, validation error in degrees, CPU seconds so far)`` per epoch of a ``log.csv``
    (CPU seconds NaN where the log predates that column)."""
    rows, cpu = [], 0.0
    with open(log_csv, newline="") as f:
        for row in csv.DictReader(f):
            if not row.get("seen"):
                raise ValueError(f"{log_csv}: no 'seen' column (written by an older imubench train)")
            c = row.get("cpu_seconds")
            cpu = cpu + float(c) if c else float("nan")
            rows.append((int(row["seen"]), float(row["val_incl_deg"]), cpu))
    return rows


def checkpoint_point(path: str | os.PathLike) -> tuple[int, float]:
    """``(examples seen up to the best epoch, validation error in degrees)`` of a checkpoint."""
    meta = read_checkpoint(path)["metadata"]
    tr = meta["training"]
    if learned_model(tr["model"]).is_sequence:
        per_epoch = int(tr["sequences_per_epoch"]) * int(tr["seq_len"])
    else:
        per_epoch = int(tr["windows_per_epoch"])
    if per_epoch <= 0:
        raise ValueError(f"{path}: examples per epoch not recorded (all windows per epoch)")
    return int(meta["best_epoch"]) * per_epoch, float(meta["val_incl_deg"])


def plot_learning_curves(curves: dict[str, str | os.PathLike], out: str | os.PathLike,
                         points: dict[str, str | os.PathLike] | None = None, title: str = "",
                         xlabel: str = "training examples seen (windows; GRU: samples)", log_y: bool = False) -> Path:
    """Plot validation error against examples seen on a log x axis (and a log y axis with
    ``log_y``, for curves that span more than a decade): one line per ``log.csv`` in ``curves``
    (label -> path), one marker per checkpoint in ``points``; writes ``out`` (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, path in curves.items():
        rows = read_curve(path)
        ax.plot([r[0] for r in rows], [r[1] for r in rows], "o-", ms=3, label=label)
    for label, path in (points or {}).items():
        x, y = checkpoint_point(path)
        ax.plot([x], [y], "k*", ms=10)
        ax.annotate(label, (x, y), textcoords="offset points", xytext=(6, 4), fontsize=8)
    ax.set_xscale("log")
    if log_y:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("validation inclination RMSE (deg, mean of trials)")
    ax.grid(True, which="both", alpha=0.3)
    if curves:
        ax.legend(fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
