"""Learning-rate range test (Smith 2017, the "cyclical learning rate" finder the paper used).

The learning rate grows exponentially from ``start_lr`` to ``end_lr`` over ``iters`` batches
while the (exponentially smoothed, bias-corrected) loss is recorded; the run stops early when
the loss exceeds ``diverge`` × its best value. The suggestion is the learning rate at the
steepest descent of the smoothed loss against log(lr), as in the paper (Fig. 2); because the loss
also falls simply from training progress, that rule tends to pick a low rate, so the result also
gives ``min_over_10``, a tenth of the rate at the loss minimum (the fastai rule). The network's
initial state is restored afterwards.
"""
from __future__ import annotations

import copy
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import torch

__all__ = ["find_lr", "plot_lr_find"]


def find_lr(net: torch.nn.Module, batches: Iterator, batch_loss: Callable[[torch.nn.Module, object], torch.Tensor],
            start_lr: float = 1e-6, end_lr: float = 1.0, iters: int = 100, smooth: float = 0.9,
            diverge: float = 4.0) -> dict:
    """Run the range test with Adam; returns ``{"lr": [...], "loss": [...], "suggestion": lr,
    "min_over_10": lr}``."""
    if not 0 < start_lr < end_lr:
        raise ValueError(f"need 0 < start_lr < end_lr, got {start_lr}, {end_lr}")
    saved = copy.deepcopy(net.state_dict())
    opt = torch.optim.Adam(net.parameters(), lr=start_lr)
    gamma = (end_lr / start_lr) ** (1.0 / max(1, iters - 1))
    lrs, losses = [], []
    avg, best = 0.0, float("inf")
    net.train()
    try:
        for i in range(iters):
            try:
                batch = next(batches)
            except StopIteration:
                break
            lr = start_lr * gamma ** i
            for g in opt.param_groups:
                g["lr"] = lr
            opt.zero_grad(set_to_none=True)
            loss = batch_loss(net, batch)
            if not torch.isfinite(loss):
                break
            loss.backward()
            opt.step()
            avg = smooth * avg + (1 - smooth) * loss.item()
            sm = avg / (1 - smooth ** (i + 1))
            lrs.append(lr)
            losses.append(sm)
            best = min(best, sm)
            if sm > diverge * best and i > 5:
                break
    finally:
        net.load_state_dict(saved)
    lr_min = float(lrs[int(np.argmin(losses))]) if lrs else float("nan")
    return {"lr": lrs, "loss": losses, "suggestion": suggest(lrs, losses), "min_over_10": lr_min / 10}


def suggest(lrs: list[float], losses: list[float]) -> float:
    """The learning rate of the steepest negative slope of loss vs log10(lr) (before the minimum)."""
    if len(lrs) < 3:
        return float(lrs[0]) if lrs else float("nan")
    lr = np.asarray(lrs)
    loss = np.asarray(losses)
    stop = int(np.argmin(loss)) + 1
    if stop < 3:
        return float(lr[0])
    slope = np.gradient(loss[:stop], np.log10(lr[:stop]))
    return float(lr[int(np.argmin(slope))])


def plot_lr_find(result: dict, path: str | Path, title: str = "") -> Path:
    """Loss against learning rate (log axis), the suggestion marked; written as PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    path = Path(path)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogx(result["lr"], result["loss"], color="tab:blue")
    s = result["suggestion"]
    if np.isfinite(s):
        ax.axvline(s, color="tab:red", ls="--", label=f"steepest descent: {s:.3g}")
    m = result.get("min_over_10", float("nan"))
    if np.isfinite(m):
        ax.axvline(m, color="tab:green", ls=":", label=f"minimum / 10: {m:.3g}")
    if np.isfinite(s) or np.isfinite(m):
        ax.legend()
    ax.set_xlabel("learning rate")
    ax.set_ylabel("smoothed training loss")
    ax.set_title(title or "learning-rate range test")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
