"""The training loop behind ``imubench train``: :func:`train`.

Reproducibility: the network is initialised from ``seed``; every epoch draws its batches from
``numpy.random.default_rng([seed, epoch])`` and reseeds torch from ``(seed, epoch)``, so a run
resumed after epoch k continues exactly as the uninterrupted run (same thread count, CPU).
The settings are a :class:`~.config.TrainConfig`, batches come from the task of
:mod:`.tasks`, and what a run writes (``best.pt``, ``last.pt``, ``log.csv``, ``curve.png``,
``lr_find.*``) is in :mod:`.outputs`.
"""
from __future__ import annotations

import fnmatch
import json
import math
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from datetime import UTC, datetime
from typing import Any

import numpy as np
import torch

from ..core.codehash import hash_memo
from ..core.metrics import evaluate
from ..core.trial import Trial
from ..datasets.base import get_dataset, parse_dataset_spec
from ..datasets.trialcache import cached_trial
from ..estimators.learned import models
from ..estimators.learned.networks import NORMALISATION, build_network
from ..estimators.learned.windows import window_split
from ..runner.plan import options_by_dataset
from ..runner.provenance import source_version
from .config import TrainConfig
from .data import TrainingSet, random_synthetic_trials, split_by_trial, window_training_trial
from .lr_finder import find_lr
from .memory import tune_malloc
from .outputs import Progress, RunFolder
from .tasks import make_task

__all__ = ["TrainConfig", "train"]

#: the sub-packages whose source a checkpoint's ``code_version`` hashes
SOURCES = ("estimators/learned", "training")


def _validate(cfg: TrainConfig, net: torch.nn.Module, trials: list[Trial]) -> dict[str, float]:
    """Inclination RMSE (deg, eval_mask samples) per validation trial, by the estimator's own inference path."""
    cls = cfg.spec.estimator_class()
    params = {"device": cfg.device} if "device" in cls.param_spec else {}
    if "stride" in cls.param_spec:
        params["stride"] = cfg.val_stride
    est = cls.from_network(net, **params)
    out = {t.key: float(evaluate(t, est.estimate(t))["inclination"]) for t in trials}
    net.train()
    return out


def _load_trials(cfg: TrainConfig) -> list[Trial]:
    """The trials of ``cfg.datasets`` (``--trials`` glob applied), minus ``--exclude`` (never loaded)."""
    trials: list[Trial] = []
    options = options_by_dataset(cfg.datasets, cfg.dataset_options, not_in="trained on")
    for spec in cfg.datasets:
        name, split = parse_dataset_spec(spec.strip())
        ds = get_dataset(name, data_root=cfg.data_root, options=options.get(name))
        for trial_name in ds.trials(split, cfg.trials):
            key = f"{name}/{trial_name}"
            if cfg.exclude and any(fnmatch.fnmatchcase(key, p) for p in cfg.exclude):
                continue
            trials.append(cached_trial(ds, trial_name))
    hash_memo().save()  # the files' digests, once: the next run only stats the files
    if not trials:
        raise ValueError(f"no trials selected from {', '.join(cfg.datasets)}"
                         + (f" with --trials {cfg.trials}" if cfg.trials else ""))
    keys = [t.key for t in trials]
    dup = {k for k in keys if keys.count(k) > 1}
    if dup:
        raise ValueError(f"trials listed twice in --datasets: {', '.join(sorted(dup))}")
    return sorted(trials, key=lambda t: t.key)


def _epoch_lr(cfg: TrainConfig, epoch: int) -> float:
    if cfg.lr_schedule == "cosine":
        return cfg.lr * (0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * epoch / cfg.epochs)))
    return cfg.lr


def _seed_epoch(cfg: TrainConfig, epoch: int) -> np.random.Generator:
    torch.manual_seed(cfg.seed * 1_000_003 + epoch)
    return np.random.default_rng([cfg.seed, epoch])


def train(cfg: TrainConfig, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Train one network; returns a summary (paths, best validation error, timings)."""
    log = log or (lambda s: None)
    torch.set_num_threads(int(cfg.threads))
    if cfg.malloc_tuning:
        tune_malloc()
    device = models.resolve_device(cfg.device)
    folder = RunFolder(cfg.out)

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
    rate = float(getattr(net, "input_rate", 0.0))   # window networks with --net input_rate=HZ: a fixed window duration
    if cfg.is_sequence:
        data = TrainingSet(train_trials)
    else:   # as the estimator prepares a trial: derotated (--net derotate=1) and resampled (--net input_rate=HZ)
        prepared = [window_training_trial(t, rate, bool(getattr(net, "derotate", False))) for t in train_trials]
        frames = [f for _, f in prepared]
        data = TrainingSet([t for t, _ in prepared], None if frames[0] is None else frames)
    window = None if cfg.is_sequence else net.window
    task = make_task(cfg, data, window)
    meta: dict[str, Any] = {
        "arch": cfg.model, "config": net.config(), "window": window,
        # the window's future half, in the network's input samples: at the trial's own rate, or at
        # input_rate_hz when the input is resampled (the estimator's tags add stride and filter)
        "lookahead_samples": 0 if window is None else window_split(window)[1],
        "input_rate_hz": rate or None,
        "normalisation": dict(NORMALISATION), "target": "reference attitude with ZYX yaw = 0, sensor -> earth",
        "loss": cfg.loss, "train_trials": [t.key for t in train_trials if t.dataset != "synthetic-random"],
        "synthetic_trials": synth_record, "val_trials": [t.key for t in val_trials],
        "training": {k: v for k, v in asdict(cfg).items() if k not in ("progress", "resume", "lr_find")},
        "fingerprint": cfg.fingerprint(), "code_version": source_version(*SOURCES), "torch": torch.__version__,
        "python": platform.python_version(), "n_parameters": int(sum(p.numel() for p in net.parameters())),
        "n_training_samples": data.n_samples,
    }
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)

    if cfg.lr_find:
        rng = _seed_epoch(cfg, 1_000_000)  # a stream no training epoch uses
        batches = (b for _ in range(1000) for b in task.batches(rng, net))
        res = find_lr(net, batches, lambda n, b: task.loss(n, b, device), iters=100)
        folder.write_lr_find(res, f"{cfg.model}: learning-rate range test ({cfg.loss})")
        log(f"suggested learning rate: steepest descent {res['suggestion']:.3g}, minimum/10 {res['min_over_10']:.3g}")
        return {"lr_find": res, "out": str(folder.out)}

    history: list[dict[str, Any]] = []
    start, best_val, train_seconds = 0, float("inf"), 0.0
    state = folder.resume_state(meta["fingerprint"]) if cfg.resume else None
    if state is not None:
        net.load_state_dict(state["state_dict"])
        opt.load_state_dict(state["optimizer"])
        history = json.loads(state["history"])
        start = len(history)
        best_val = min([h["val_incl_deg"] for h in history if h["val_incl_deg"] == h["val_incl_deg"]] or [float("inf")])
        train_seconds = float(state["metadata"].get("training_seconds", 0.0))
        log(f"resuming after epoch {start} from {folder.last}")
    elif cfg.resume:
        log(f"--resume: no {folder.last} yet, starting from scratch")

    bar = Progress(cfg.progress, cfg.epochs, start, task.n_batches, log)
    clip = cfg.effective_grad_clip
    try:
        for epoch in range(start, cfg.epochs):
            t0, c0 = time.perf_counter(), time.process_time()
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
                            "seconds": round(time.perf_counter() - t0, 2), "best": improved,
                            "val_per_trial": per_trial, "seen": (epoch + 1) * task.seen_per_epoch,
                            "cpu_seconds": round(time.process_time() - c0, 2)})
            meta.update({"epochs_trained": epoch + 1, "training_seconds": round(train_seconds, 1),
                         "created": datetime.now(UTC).isoformat(timespec="seconds")})
            best_meta = None
            if improved:
                best_val = score
                best_meta = dict(meta, best_epoch=epoch + 1, val_incl_deg=val, val_per_trial=per_trial,
                                 train_loss=total / max(count, 1))
            folder.save_epoch(net, opt, meta, history, best_meta, f"{cfg.model} ({cfg.loss})")
            bar.end_epoch(total / max(count, 1), val)
            bar.log(f"epoch {epoch + 1}/{cfg.epochs}: loss {total / max(count, 1):.5g}, validation inclination "
                f"RMSE {val:.3f}° ({history[-1]['seconds']:.0f} s){' *' if improved else ''}")
    finally:
        bar.close()
    best = folder.best_metadata()
    return {"out": str(folder.out), "best": str(folder.best), "best_epoch": best.get("best_epoch"),
            "val_incl_deg": best.get("val_incl_deg"), "training_seconds": train_seconds, "history": history}


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use `imubench train`")
