"""Training data: trials -> tensors for the window networks and the GRU.

Targets are the reference attitudes with ZYX yaw removed (the networks are yaw-free), sensor ->
earth; samples whose reference is missing (NaN) never count in a loss. Window samples are drawn
from *all* samples with a valid reference (rest phases included); validation scores only the
trial's ``eval_mask`` (motion phases), like the benchmark.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch

from ..core import quat as Q
from ..core.trial import Trial
from ..datasets.synthetic import SensorModel, TrialSpec, generate_trial
from ..estimators.learned.windows import (
    derotate_windows,
    from_resampled,
    gyro_frame,
    resample_signal,
    resampled_positions,
    window_split,
)

__all__ = ["TrainingSet", "split_by_trial", "random_synthetic_trials", "random_spec", "resample_trial",
           "window_training_trial"]


def split_by_trial(trials: list[Trial], val_fraction: float, seed: int) -> tuple[list[Trial], list[Trial]]:
    """Validation split by whole trials, stratified by dataset: ``round(val_fraction · n)`` trials of
    each dataset (at least one where a dataset has two or more trials and ``val_fraction > 0``)."""
    rng = np.random.default_rng([seed, 7])
    train, val = [], []
    by_ds: dict[str, list[Trial]] = {}
    for t in trials:
        by_ds.setdefault(t.dataset, []).append(t)
    for ds in sorted(by_ds):
        group = sorted(by_ds[ds], key=lambda t: t.name)
        n_val = int(round(val_fraction * len(group)))
        if val_fraction > 0 and len(group) >= 2:
            n_val = max(1, n_val)
        size = min(n_val, len(group) - 1 if len(group) > 1 else 0)
        pick = set(rng.choice(len(group), size=size, replace=False).tolist())
        for i, t in enumerate(group):
            (val if i in pick else train).append(t)
    return train, val


def resample_trial(trial: Trial, fs_new: float) -> Trial:
    """``trial`` at ``fs_new`` Hz for a fixed-rate window network: accelerometer and gyroscope by
    :func:`~imubench.estimators.learned.windows.resample_signal` (the filter the estimator applies
    at inference), the reference slerped at the new sample times (NaN where a neighbour is missing),
    ``eval_mask`` from the nearest sample; no magnetometer (the networks do not use it)."""
    if not trial.uniform:
        raise ValueError(f"{trial.key}: resampling to a fixed input rate needs uniform sampling")
    acc, fs_out = resample_signal(trial.acc, trial.fs, fs_new)
    gyr, _ = resample_signal(trial.gyr, trial.fs, fs_new)
    t = trial.t[0] + np.arange(len(acc)) / fs_out
    j, u = resampled_positions(t, trial.fs, trial.n)
    q = Q.slerp(trial.quat_ref[j], trial.quat_ref[np.minimum(j + 1, trial.n - 1)], u)
    nearest = np.clip(np.rint((t - trial.t[0]) * trial.fs).astype(np.int64), 0, trial.n - 1)
    return trial.replace(t=t, fs=fs_out, acc=acc, gyr=gyr, mag=None, quat_ref=q, eval_mask=trial.eval_mask[nearest])


def window_training_trial(trial: Trial, input_rate: float, derotate: bool) -> tuple[Trial, np.ndarray | None]:
    """``trial`` as a window network with these settings sees it, and its gyroscope frame: with
    ``derotate`` the accelerometer becomes ``acc_g`` (:func:`~imubench.estimators.learned.windows.gyro_frame`,
    at the trial's own rate) and the frame is ``q_g`` per sample (else None); then, with
    ``input_rate`` > 0, :func:`resample_trial` (the frame slerped onto the new clock). The same
    preparation as the estimator's (:func:`~imubench.estimators.learned.windows.network_signals`)."""
    frame = None
    if derotate:
        acc_g, frame = gyro_frame(trial.acc, trial.gyr, trial.sensors().dt)
        trial = trial.replace(acc=acc_g)
    if input_rate > 0 and abs(trial.fs - input_rate) > 1e-9 * input_rate:
        fs = trial.fs
        trial = resample_trial(trial, input_rate)
        if frame is not None:
            frame = from_resampled(frame, fs, trial.t)   # q_g (at fs, from the first sample) on the new clock
    return trial, frame


def random_spec(rng: np.random.Generator, name: str) -> TrialSpec:
    """A randomised synthetic motion: rate, duration, rotation and translation levels, breaks, sensor errors."""
    fs = float(rng.choice([50.0, 100.0, 200.0, 285.714]))
    rate = float(rng.uniform(5.0, 200.0))
    lo = float(rng.uniform(0.05, 0.5))
    band = (lo, lo + float(rng.uniform(0.2, 1.5)))
    acc_rms = float(rng.choice([0.2, 1.0, 3.0, 6.0]) * rng.uniform(0.5, 1.0))
    sensor = SensorModel(gyr_noise=float(rng.uniform(0.002, 0.02)), gyr_bias=float(np.radians(rng.uniform(0.0, 1.0))),
                         acc_noise=float(rng.uniform(0.01, 0.1)), acc_bias=float(rng.uniform(0.0, 0.15)), mag_noise=0.3)
    return TrialSpec(name, fs, 60.0, rate, band, acc_rms, ("synthetic-random",), breaks=bool(rng.random() < 0.4),
                     sensor=sensor)


def random_synthetic_trials(n: int, seed: int) -> tuple[list[Trial], list[dict]]:
    """``n`` randomised synthetic trials (dataset ``synthetic-random``) and their specs + seeds."""
    rng = np.random.default_rng([seed, 11])
    trials, record = [], []
    for i in range(n):
        spec = random_spec(rng, f"rand{i:03d}")
        trial_seed = int(rng.integers(2**31))
        tr = generate_trial(spec, trial_seed).replace(dataset="synthetic-random")
        trials.append(tr)
        d = asdict(spec)
        d["seed"] = trial_seed
        record.append(d)
    return trials, record


@dataclass
class _Packed:
    acc: np.ndarray      # (Ntot, 3) float32, m/s²
    gyr: np.ndarray      # (Ntot, 3) float32, rad/s
    dt: np.ndarray       # (Ntot,) float32, s
    fs: np.ndarray       # (Ntot,) float32, Hz
    q: np.ndarray        # (Ntot, 4) float32, yaw-free reference (NaN where missing)
    valid: np.ndarray    # (Ntot,) bool, reference present
    start: np.ndarray    # (Ntot,) int64, first global index of the sample's trial
    end: np.ndarray      # (Ntot,) int64, one past its last
    offsets: np.ndarray  # (n_trials + 1,)
    frame: np.ndarray | None = None  # (Ntot, 4) float64 gyroscope frame q_g (derotating networks), else None


class TrainingSet:
    """All training trials packed into flat arrays; draws window batches or sequence batches.
    ``frames`` (one (n, 4) array per trial, :func:`window_training_trial`): the trials' accelerometer
    is ``acc_g`` and every window batch is turned into its target samples' frames."""

    def __init__(self, trials: list[Trial], frames: list[np.ndarray] | None = None):
        if not trials:
            raise ValueError("no training trials")
        if frames is not None and [len(f) for f in frames] != [t.n for t in trials]:
            raise ValueError("one gyroscope frame per training trial sample is needed")
        self.keys = [t.key for t in trials]
        sizes = np.array([t.n for t in trials])
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        q = np.concatenate([Q.remove_heading(t.quat_ref) for t in trials])
        start = np.repeat(offsets[:-1], sizes)
        end = np.repeat(offsets[1:], sizes)
        self.p = _Packed(
            acc=np.concatenate([t.acc for t in trials]).astype(np.float32),
            gyr=np.concatenate([t.gyr for t in trials]).astype(np.float32),
            dt=np.concatenate([t.sensors().dt for t in trials]).astype(np.float32),
            fs=np.concatenate([np.full(t.n, t.fs) for t in trials]).astype(np.float32),
            q=q.astype(np.float32), valid=np.all(np.isfinite(q), axis=1),
            start=start, end=end, offsets=offsets,
            frame=None if frames is None else np.concatenate(frames))

    @property
    def n_samples(self) -> int:
        return int(self.p.offsets[-1])

    # -- window networks ---------------------------------------------------------------
    def window_targets(self, stride: int) -> np.ndarray:
        """Global indices of the window targets: every ``stride``-th sample of each trial with a valid reference."""
        idx = np.concatenate([np.arange(a, b, stride) for a, b in zip(self.p.offsets[:-1], self.p.offsets[1:],
                                                                      strict=True)])
        return idx[self.p.valid[idx]]

    def window_batch(self, targets: np.ndarray, window: int) -> tuple[torch.Tensor, ...]:
        """(acc (B, N, 3), gyr (B, N, 3), fs (B,), q (B, 4)) for global target indices; windows are
        edge-padded inside their own trial."""
        past, _ = window_split(window)
        idx = targets[:, None] - past + np.arange(window)[None, :]
        idx = np.clip(idx, self.p.start[targets][:, None], self.p.end[targets][:, None] - 1)
        acc = self.p.acc[idx] if self.p.frame is None else derotate_windows(self.p.acc[idx], self.p.frame[targets])
        return (torch.from_numpy(acc), torch.from_numpy(self.p.gyr[idx]),
                torch.from_numpy(self.p.fs[targets]), torch.from_numpy(self.p.q[targets]))

    # -- GRU ---------------------------------------------------------------------------
    def sequence_starts(self, rng: np.random.Generator, seq_len: int, count: int) -> np.ndarray:
        """``count`` random sequence starts, trials chosen in proportion to their length; a
        trial shorter than ``seq_len`` is used from its first sample."""
        sizes = np.diff(self.p.offsets)
        trial = rng.choice(len(sizes), size=count, p=sizes / sizes.sum())
        span = np.maximum(sizes[trial] - seq_len, 0)
        return self.p.offsets[trial] + (rng.random(count) * (span + 1)).astype(np.int64)

    def sequence_batch(self, starts: np.ndarray, seq_len: int) -> tuple[torch.Tensor, ...]:
        """(acc (B, T, 3), gyr (B, T, 3), dt (B, T), q (B, T, 4), valid (B, T)); samples past the
        end of a short trial are marked invalid."""
        idx = starts[:, None] + np.arange(seq_len)[None, :]
        inside = idx < self.p.end[starts][:, None]
        idx = np.minimum(idx, self.p.end[starts][:, None] - 1)
        valid = self.p.valid[idx] & inside
        return (torch.from_numpy(self.p.acc[idx]), torch.from_numpy(self.p.gyr[idx]),
                torch.from_numpy(self.p.dt[idx]), torch.from_numpy(np.nan_to_num(self.p.q[idx])),
                torch.from_numpy(valid))
