"""The training loop behind ``imubench train``.

Reproducibility: the network is initialised from ``seed``; every epoch draws its batches from
``numpy.random.default_rng([seed, epoch])`` and reseeds torch from ``(seed, epoch)``, so a run
resumed after epoch k continues exactly as the uninterrupted run (same thread count, CPU).
Output folder ``out``: ``best.pt`` (the checkpoint of the best validation epoch: the deliverable),
``last.pt`` (weights + optimizer + history, for ``--resume``), ``log.csv``, ``curve.png`` and,
with ``--lr-find``, ``lr_find.csv`` and ``lr_find.png``.
"""
from __future__ import annotations

import csv
import fnmatch
import hashlib
import json
import math
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import torch

from .. import __version__
from ..core.metrics import evaluate
from ..core.trial import Trial
from ..datasets.base import get_dataset, parse_dataset_spec
from ..estimators.learned import models as M
from ..estimators.learned.checkpoint import CheckpointError, read_checkpoint, save_checkpoint
from ..estimators.learned.losses import get_loss
from ..estimators.learned.networks import NETWORKS, NORMALISATION, build_network
from ..estimators.learned.windows import window_split
from .data import TrainingSet, random_synthetic_trials, split_by_trial
from .lr_finder import find_lr, plot_lr_find

__all__ = ["TrainConfig", "train", "code_version", "ESTIMATORS"]

ESTIMATORS = {"modela": M.ModelAEstimator, "modelb": M.ModelBEstimator, "modelc": M.ModelCEstimator,
              "gru": M.GRUEstimator, "grucf": M.GatedCFEstimator}

#: config fields that may change between a run and its resumption
_RESUMABLE_CHANGES = {"epochs", "resume", "threads", "progress", "out", "lr_find", "command"}


@dataclass
class TrainConfig:
    """Everything that defines a training run (stored in the checkpoint's metadata)."""

    model: str
    datasets: list[str]
    out: str
    data_root: str | None = None
    trials: str | None = None            # glob on trial names (comma-separated alternatives)
    exclude: list[str] | None = None     # globs on trial keys "dataset/name" to leave out entirely
    epochs: int = 50
    loss: str = "qme"
    batch_size: int | None = None        # windows (A/B/C) or sequences (GRU); None: 500 / 32
    lr: float = 0.00156
    lr_schedule: str = "constant"        # "constant" (paper) or "cosine" (per epoch, to lr/100)
    weight_decay: float = 0.0
    grad_clip: float | None = None       # max gradient norm; None: off for A/B/C, 1.0 for the GRU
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
    net: dict[str, Any] = field(default_factory=dict)   # network constructor overrides (widths)
    resume: bool = False
    progress: bool = True
    lr_find: bool = False
    command: str = ""                    # the command line that started the run (for the record)

    def __post_init__(self) -> None:
        self.model = self.model.strip().lower()
        if self.model not in NETWORKS:
            raise ValueError(f"unknown model '{self.model}'; models: {', '.join(NETWORKS)}")
        get_loss(self.loss)
        if self.lr_schedule not in ("constant", "cosine"):
            raise ValueError(f"lr_schedule must be 'constant' or 'cosine', got {self.lr_schedule!r}")
        if self.epochs < 1:
            raise ValueError("epochs must be >= 1")
        if self.burn_in and (self.model != "grucf" or self.init_from_reference):
            raise ValueError("burn_in is for grucf, and excludes init_from_reference")

    @property
    def is_sequence(self) -> bool:
        return self.model in ("gru", "grucf")

    @property
    def effective_batch_size(self) -> int:
        return int(self.batch_size or (32 if self.is_sequence else 500))

    @property
    def effective_grad_clip(self) -> float:
        if self.grad_clip is None:
            return 1.0 if self.is_sequence else 0.0
        return float(self.grad_clip)

    def fingerprint(self) -> str:
        """Hash of the settings a resumed run must share with the original."""
        d = {k: v for k, v in asdict(self).items() if k not in _RESUMABLE_CHANGES}
        if self.lr_schedule == "cosine":
            d["epochs"] = self.epochs
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def code_version() -> dict[str, Any]:
    """imubench version, git commit (and whether the tree is dirty), hash of the learned/training sources."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(list((root / "estimators" / "learned").glob("*.py")) + list((root / "training").glob("*.py"))):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    out: dict[str, Any] = {"imubench": __version__, "source_sha256": h.hexdigest()[:16]}
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
            dirty = subprocess.run(["git", "status", "--porcelain", "--", "imubench/estimators/learned", "imubench/training"],
                                   cwd=root.parent, capture_output=True, text=True, timeout=5)
            out["git_dirty"] = bool(dirty.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return out


# -- tasks: how batches are drawn and scored for each family ------------------------------------
class _WindowTask:
    def __init__(self, cfg: TrainConfig, data: TrainingSet, window: int):
        self.cfg, self.data, self.window = cfg, data, window
        self.targets = data.window_targets(cfg.stride)
        if len(self.targets) == 0:
            raise ValueError("no training windows: no sample with a valid reference")
        self.per_epoch = min(cfg.windows_per_epoch or len(self.targets), len(self.targets))
        self.loss_fn = get_loss(cfg.loss)

    @property
    def n_batches(self) -> int:
        return math.ceil(self.per_epoch / self.cfg.effective_batch_size)

    def batches(self, rng: np.random.Generator, net: torch.nn.Module | None = None) -> Iterator:
        order = rng.permutation(len(self.targets))[: self.per_epoch]
        bs = self.cfg.effective_batch_size
        for i in range(0, len(order), bs):
            yield self.data.window_batch(np.sort(self.targets[order[i:i + bs]]), self.window)

    def loss(self, net: torch.nn.Module, batch, device: torch.device) -> torch.Tensor:
        acc, gyr, fs, q = (b.to(device) for b in batch)
        return self.loss_fn(net(acc, gyr, fs), q)

    def train_step(self, net: torch.nn.Module, batch, device: torch.device) -> torch.Tensor:
        """Forward and backward of one batch; returns the (detached) loss."""
        loss = self.loss(net, batch, device)
        _check_finite(loss)
        loss.backward()
        return loss.detach()


class _SequenceTask:
    def __init__(self, cfg: TrainConfig, data: TrainingSet):
        self.cfg, self.data = cfg, data
        self.count = cfg.sequences_per_epoch or max(1, data.n_samples // cfg.seq_len)
        self.loss_fn = get_loss(cfg.loss)

    @property
    def n_batches(self) -> int:
        return math.ceil(self.count / self.cfg.effective_batch_size)

    def batches(self, rng: np.random.Generator, net: torch.nn.Module | None = None) -> Iterator:
        """Batches ``(acc, gyr, dt, q, valid, state)`` of the epoch; ``state`` is None (the network's
        initial state) or, with ``burn_in``, the state ``net`` (as it is now) reaches before each sequence."""
        starts = self.data.sequence_starts(rng, self.cfg.seq_len, self.count)
        states = self.prefix_states(net, starts) if self.cfg.burn_in else None
        bs = self.cfg.effective_batch_size
        for i in range(0, len(starts), bs):
            acc, gyr, dt, q, valid = self.data.sequence_batch(starts[i:i + bs], self.cfg.seq_len)
            valid[:, : self.cfg.warmup] = False
            state = None if states is None else tuple(torch.from_numpy(x[i:i + bs]) for x in states)
            yield acc, gyr, dt, q, valid, state

    def prefix_states(self, net: torch.nn.Module, starts: np.ndarray) -> list[np.ndarray]:
        """grucf state (float32 arrays, one row per start) after running ``net`` without gradient
        over its trial from the first sample up to, not including, each global index in ``starts``."""
        p = self.data.p
        rows: list[list[np.ndarray] | None] = [None] * len(starts)
        with torch.no_grad():
            for t0 in np.unique(p.start[starts]):
                mine = np.flatnonzero(p.start[starts] == t0)
                mine = mine[np.argsort(starts[mine], kind="stable")]
                init = net.initial_state(torch.from_numpy(p.acc[t0:t0 + 1]).double())
                state = [x[0].double().cpu().numpy().copy() for x in init]
                k = t0
                for j in mine:
                    s = int(starts[j])
                    if s > k:
                        M.gatedcf_advance(net, p.acc[k:s], p.gyr[k:s], p.dt[k:s], state)
                        k = s
                    rows[j] = [x.copy() for x in state]
        return [np.stack([r[i] for r in rows]).astype(np.float32) for i in range(len(rows[0]))]

    @staticmethod
    def _on(batch, device: torch.device):
        """A batch's tensors and start state (or None) on ``device``."""
        state = None if batch[5] is None else tuple(x.to(device) for x in batch[5])
        return (*(b.to(device) for b in batch[:5]), state)

    def loss(self, net: torch.nn.Module, batch, device: torch.device) -> torch.Tensor:
        acc, gyr, dt, q, valid, state = self._on(batch, device)
        pred, _ = net(acc, gyr, dt, state)
        return self.loss_fn(pred[valid], q[valid])

    def train_step(self, net: torch.nn.Module, batch, device: torch.device) -> torch.Tensor:
        """Forward and backward of one batch of sequences, truncated every ``tbptt`` samples
        (the state carries over, detached); the gradient is that of the loss over all valid samples."""
        acc, gyr, dt, q, valid, state = self._on(batch, device)
        chunk = self.cfg.tbptt if 0 < self.cfg.tbptt < acc.shape[1] else acc.shape[1]
        n_valid = valid.sum().clamp_min(1)
        total = torch.zeros((), device=device)
        if self.cfg.init_from_reference:
            if not hasattr(net, "initial_state"):
                raise ValueError(f"init_from_reference needs a network with a settable initial attitude, not {self.cfg.model}")
            acc_state = net.initial_state(acc[:, 0])
            have = q[:, 0].norm(dim=-1, keepdim=True) > 0.5          # a missing reference is a zero row
            ref_state = net.initial_state(acc[:, 0], q0=torch.where(have, q[:, 0], acc_state[0]))
            state = tuple(torch.where(have, r, a) for r, a in zip(ref_state, acc_state))
        for i in range(0, acc.shape[1], chunk):
            sl = slice(i, i + chunk)
            pred, state = net(acc[:, sl], gyr[:, sl], dt[:, sl], state)
            v = valid[:, sl]
            if v.any():
                loss = self.loss_fn(pred[v], q[:, sl][v]) * (v.sum() / n_valid)
                _check_finite(loss)
                loss.backward()
                total = total + loss.detach()
            state = tuple(x.detach() for x in state) if isinstance(state, tuple) else state.detach()
        return total


def _check_finite(loss: torch.Tensor) -> None:
    if not torch.isfinite(loss):
        raise FloatingPointError("non-finite training loss; lower --lr")


def _validate(cfg: TrainConfig, net: torch.nn.Module, trials: list[Trial]) -> dict[str, float]:
    """Inclination RMSE (deg, eval_mask samples) per validation trial, by the estimator's own inference path."""
    cls = ESTIMATORS[cfg.model]
    params = {} if cfg.model == "grucf" else {"device": cfg.device}
    if not cfg.is_sequence:
        params["stride"] = cfg.val_stride
    est = cls.from_network(net, **params)
    out = {t.key: float(evaluate(t, est.estimate(t))["inclination"]) for t in trials}
    net.train()
    return out


def _load_trials(cfg: TrainConfig) -> list[Trial]:
    """The trials of ``cfg.datasets`` (``--trials`` glob applied), minus ``--exclude`` (never loaded)."""
    trials: list[Trial] = []
    for spec in cfg.datasets:
        name, split = parse_dataset_spec(spec.strip())
        ds = get_dataset(name, data_root=cfg.data_root)
        for trial_name in ds.trials(split, cfg.trials):
            key = f"{name}/{trial_name}"
            if cfg.exclude and any(fnmatch.fnmatchcase(key, p) for p in cfg.exclude):
                continue
            trials.append(ds.load_trial(trial_name))
    if not trials:
        raise ValueError(f"no trials selected from {', '.join(cfg.datasets)}"
                         + (f" with --trials {cfg.trials}" if cfg.trials else ""))
    keys = [t.key for t in trials]
    dup = {k for k in keys if keys.count(k) > 1}
    if dup:
        raise ValueError(f"trials listed twice in --datasets: {', '.join(sorted(dup))}")
    return sorted(trials, key=lambda t: t.key)


def _write_log(path: Path, history: list[dict[str, Any]]) -> None:
    fields = ["epoch", "train_loss", "val_incl_deg", "lr", "seconds", "best"]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for row in history:
            w.writerow(row)


def _plot_curve(path: Path, history: list[dict[str, Any]], title: str) -> None:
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


def _epoch_lr(cfg: TrainConfig, epoch: int) -> float:
    if cfg.lr_schedule == "cosine":
        return cfg.lr * (0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * epoch / cfg.epochs)))
    return cfg.lr


def _seed_epoch(cfg: TrainConfig, epoch: int) -> np.random.Generator:
    torch.manual_seed(cfg.seed * 1_000_003 + epoch)
    return np.random.default_rng([cfg.seed, epoch])


class _Progress:
    """A rich progress bar (epoch, batch, loss, validation error, ETA); silent when disabled."""

    def __init__(self, enabled: bool, epochs: int, first: int, n_batches: int, log: Callable[[str], None]):
        self.enabled, self._log = enabled, log
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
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


def train(cfg: TrainConfig, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Train one network; returns a summary (paths, best validation error, timings)."""
    log = log or (lambda s: None)
    torch.set_num_threads(int(cfg.threads))
    device = M.resolve_device(cfg.device)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)

    real = _load_trials(cfg)
    if cfg.val_trials:
        wanted = set(cfg.val_trials)
        missing = wanted - {t.key for t in real}
        if missing:
            raise ValueError(f"validation trials not among the loaded trials: {', '.join(sorted(missing))}")
        train_trials = [t for t in real if t.key not in wanted]
        val_trials = [t for t in real if t.key in wanted]
    else:  # only trials with scored samples can validate; the others always train
        scored = [t for t in real if t.eval_mask.any()]
        train_trials, val_trials = split_by_trial(scored, cfg.val_fraction, cfg.seed)
        train_trials = sorted(train_trials + [t for t in real if not t.eval_mask.any()], key=lambda t: t.key)
    synth_record: list[dict] = []
    if cfg.synthetic:
        synth, synth_record = random_synthetic_trials(cfg.synthetic, cfg.seed)
        train_trials = train_trials + synth
    if not train_trials:
        raise ValueError("no training trials left after the validation split")
    log(f"training trials ({len(train_trials)}): {', '.join(t.key for t in train_trials)}")
    log(f"validation trials ({len(val_trials)}): {', '.join(t.key for t in val_trials) or 'none'}")

    torch.manual_seed(cfg.seed)
    net = build_network(cfg.model, **cfg.net).to(device)
    data = TrainingSet(train_trials)
    task = _SequenceTask(cfg, data) if cfg.is_sequence else _WindowTask(cfg, data, net.window)
    window = None if cfg.is_sequence else net.window
    meta: dict[str, Any] = {
        "arch": cfg.model, "config": net.config(), "window": window,
        "lookahead_samples": 0 if window is None else window_split(window)[1],
        "normalisation": dict(NORMALISATION), "target": "reference attitude with ZYX yaw = 0, sensor -> earth",
        "loss": cfg.loss, "train_trials": [t.key for t in train_trials if t.dataset != "synthetic-random"],
        "synthetic_trials": synth_record, "val_trials": [t.key for t in val_trials],
        "training": {k: v for k, v in asdict(cfg).items() if k not in ("progress", "resume", "lr_find")},
        "fingerprint": cfg.fingerprint(), "code_version": code_version(), "torch": torch.__version__,
        "python": platform.python_version(), "n_parameters": int(sum(p.numel() for p in net.parameters())),
        "n_training_samples": data.n_samples,
    }
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)

    if cfg.lr_find:
        rng = _seed_epoch(cfg, 1_000_000)  # a stream no training epoch uses
        batches = (b for _ in range(1000) for b in task.batches(rng, net))
        res = find_lr(net, batches, lambda n, b: task.loss(n, b, device), iters=100)
        with open(out / "lr_find.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["lr", "smoothed_loss"])
            w.writerows(zip(res["lr"], res["loss"]))
        plot_lr_find(res, out / "lr_find.png", f"{cfg.model}: learning-rate range test ({cfg.loss})")
        log(f"suggested learning rate: steepest descent {res['suggestion']:.3g}, minimum/10 {res['min_over_10']:.3g}")
        return {"lr_find": res, "out": str(out)}

    history: list[dict[str, Any]] = []
    start, best_val, train_seconds = 0, float("inf"), 0.0
    last_path, best_path = out / "last.pt", out / "best.pt"
    if cfg.resume and last_path.is_file():
        state = read_checkpoint(last_path)
        if state["metadata"].get("fingerprint") != meta["fingerprint"]:
            raise CheckpointError(f"{last_path}: was written by a run with other settings (fingerprint "
                                  f"{state['metadata'].get('fingerprint')} != {meta['fingerprint']}); "
                                  f"use another --out or the original settings")
        net.load_state_dict(state["state_dict"])
        opt.load_state_dict(state["optimizer"])
        history = json.loads(state["history"])
        start = len(history)
        best_val = min([h["val_incl_deg"] for h in history if h["val_incl_deg"] == h["val_incl_deg"]] or [float("inf")])
        train_seconds = float(state["metadata"].get("training_seconds", 0.0))
        log(f"resuming after epoch {start} from {last_path}")
    elif cfg.resume:
        log(f"--resume: no {last_path} yet, starting from scratch")

    bar = _Progress(cfg.progress, cfg.epochs, start, task.n_batches, log)
    clip = cfg.effective_grad_clip
    try:
        for epoch in range(start, cfg.epochs):
            t0 = time.perf_counter()
            rng = _seed_epoch(cfg, epoch)
            lr = _epoch_lr(cfg, epoch)
            for g in opt.param_groups:
                g["lr"] = lr
            net.train()
            bar.start_epoch(epoch, cfg.epochs)
            total, count = 0.0, 0
            for batch in task.batches(rng, net):
                opt.zero_grad(set_to_none=True)
                loss = task.train_step(net, batch, device)
                if clip > 0:
                    torch.nn.utils.clip_grad_norm_(net.parameters(), clip)
                opt.step()
                lv = loss.item()
                total += lv
                count += 1
                bar.batch(lv)
            per_trial = _validate(cfg, net, val_trials) if val_trials else {}
            scores = [v for v in per_trial.values() if v == v]
            val = float(np.mean(scores)) if scores else float("nan")
            train_seconds += time.perf_counter() - t0
            score = val if scores else total / max(count, 1)
            improved = score < best_val
            history.append({"epoch": epoch + 1, "train_loss": total / max(count, 1), "val_incl_deg": val, "lr": lr,
                            "seconds": round(time.perf_counter() - t0, 2), "best": improved, "val_per_trial": per_trial})
            meta.update({"epochs_trained": epoch + 1, "training_seconds": round(train_seconds, 1),
                         "created": datetime.now(timezone.utc).isoformat(timespec="seconds")})
            if improved:
                best_val = score
                best_meta = dict(meta, best_epoch=epoch + 1, val_incl_deg=val, val_per_trial=per_trial,
                                 train_loss=total / max(count, 1))
                save_checkpoint(best_path, net, best_meta)
            save_checkpoint(last_path, net, dict(meta, val_incl_deg=val),
                            extra={"optimizer": opt.state_dict(), "history": json.dumps(history)})
            _write_log(out / "log.csv", history)
            _plot_curve(out / "curve.png", history, f"{cfg.model} ({cfg.loss})")
            bar.end_epoch(total / max(count, 1), val)
            bar.log(f"epoch {epoch + 1}/{cfg.epochs}: loss {total / max(count, 1):.5g}, validation inclination "
                f"RMSE {val:.3f}° ({history[-1]['seconds']:.0f} s){' *' if improved else ''}")
    finally:
        bar.close()
    best = read_checkpoint(best_path)["metadata"] if best_path.is_file() else {}
    return {"out": str(out), "best": str(best_path), "best_epoch": best.get("best_epoch"),
            "val_incl_deg": best.get("val_incl_deg"), "training_seconds": train_seconds, "history": history}


def export(best: str | Path, dest: str | Path) -> Path:
    """Copy a ``best.pt`` to ``dest`` after checking it loads (used to ship weights)."""
    read_checkpoint(best)
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(best, dest)
    return dest


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use `imubench train`")
