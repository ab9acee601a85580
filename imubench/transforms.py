"""Trial transforms for generalisation sweeps: resampling, sensor errors, disturbances.

A transform is written ``name=value[unit]`` (e.g. ``rate=50``, ``gyro_bias=0.5deg/s``,
``acc_noise=0.05m/s2``); several compose left to right (``"rate=100;gyro_noise=0.01"``).
Random transforms are seeded from the trial key and the transform text, so the same sweep
always perturbs the same trial in the same way. Every transform records itself in
``trial.meta["transforms"]``.

| name | value | effect |
|---|---|---|
| ``rate`` | Hz | resample IMU to the rate (polyphase, anti-aliased); reference slerped on the sphere |
| ``gyro_bias`` | rad/s (or deg/s) | constant bias added to every gyro axis, random sign per axis |
| ``gyro_noise`` | rad/s (or deg/s) | white Gaussian noise, this std per sample and axis |
| ``acc_bias`` | m/s² (or g) | constant bias, random sign per axis |
| ``acc_noise`` | m/s² (or g) | white Gaussian noise |
| ``gyro_clip`` | rad/s (or deg/s) | saturate the gyro at ± this range |
| ``drop`` | fraction | remove this fraction of samples in gaps of 5–50 samples (time keeps its gaps) |
| ``jitter`` | s (or ms) | Gaussian jitter on the time stamps, order preserved; estimators see the jittered t |
| ``mag_disturbance`` | µT | an earth-frame field offset over the middle 20 % of the trial (needs the reference) |
| ``copy`` | index | no change: a labelled copy (scaling benchmarks repeat the data with it) |
"""
from __future__ import annotations

import hashlib
import re
from fractions import Fraction

import numpy as np

from .core import quat as Q
from .core.constants import STANDARD_GRAVITY
from .core.errors import UsageError
from .core.trial import Trial

__all__ = ["parse_transform", "apply_transforms", "TRANSFORMS", "TransformError", "resample"]

GRAVITY = STANDARD_GRAVITY  # the unit 'g', m/s²


class TransformError(UsageError):
    """A transform spec that cannot be parsed or applied to this trial."""


_UNITS = {
    "rate": {"": 1.0, "hz": 1.0},
    "gyro_bias": {"": 1.0, "rad/s": 1.0, "deg/s": np.pi / 180},
    "gyro_noise": {"": 1.0, "rad/s": 1.0, "deg/s": np.pi / 180},
    "gyro_clip": {"": 1.0, "rad/s": 1.0, "deg/s": np.pi / 180},
    "acc_bias": {"": 1.0, "m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0, "g": GRAVITY},
    "acc_noise": {"": 1.0, "m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0, "g": GRAVITY},
    "drop": {"": 1.0, "%": 0.01},
    "jitter": {"": 1.0, "s": 1.0, "ms": 1e-3},
    "mag_disturbance": {"": 1.0, "ut": 1.0, "µt": 1.0},
    "copy": {"": 1.0},
}
TRANSFORMS = tuple(_UNITS)
_SPEC = re.compile(r"^\s*([a-z_]+)\s*=\s*([-+0-9.eE]+)\s*([^\s]*)\s*$")


def parse_transform(spec: str) -> tuple[str, float]:
    """``"gyro_bias=0.5deg/s"`` -> ``("gyro_bias", 0.008726…)`` in SI units."""
    m = _SPEC.match(spec)
    if not m:
        raise TransformError(f"transform {spec!r}: expected NAME=VALUE[UNIT], e.g. rate=100 or gyro_bias=0.5deg/s")
    name, value, unit = m.group(1), float(m.group(2)), m.group(3).lower()
    if name not in _UNITS:
        raise TransformError(f"unknown transform '{name}'; valid transforms: {', '.join(TRANSFORMS)}")
    if unit not in _UNITS[name]:
        raise TransformError(f"transform {spec!r}: unit '{unit}' not one of {sorted(u for u in _UNITS[name] if u)}")
    value *= _UNITS[name][unit]
    if name == "rate" and value <= 0 or name != "rate" and value < 0:
        raise TransformError(f"transform {spec!r}: value must be positive")
    if name == "drop" and value >= 0.9:
        raise TransformError(f"transform {spec!r}: cannot drop 90 % or more of the samples")
    return name, value


def _rng(trial: Trial, spec: str) -> np.random.Generator:
    seed = int.from_bytes(hashlib.sha256(f"{trial.key}|{spec}".encode()).digest()[:8], "little")
    return np.random.default_rng(seed)


def _interp_quat(t_src: np.ndarray, q: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Slerp between neighbouring samples; NaN where a neighbour is NaN or outside the range."""
    idx = np.clip(np.searchsorted(t_src, t_new, side="right") - 1, 0, len(t_src) - 2)
    u = (t_new - t_src[idx]) / (t_src[idx + 1] - t_src[idx])
    out = Q.slerp(q[idx], q[idx + 1], np.clip(u, 0.0, 1.0))
    outside = (t_new < t_src[0] - 1e-12) | (t_new > t_src[-1] + 1e-12)
    out[outside] = np.nan
    return out


def resample(trial: Trial, fs_new: float) -> Trial:
    """Resample a uniformly sampled trial to ``fs_new`` Hz.

    IMU signals: polyphase filtering (``scipy.signal.resample_poly``, Kaiser anti-aliasing
    filter, linear end padding) with the rate ratio as a fraction (denominator ≤ 1000); the
    reference: slerp at the new times; ``eval_mask``: nearest sample.
    """
    from scipy.signal import resample_poly  # here: importing scipy.signal takes ~1 s

    if not trial.uniform:
        raise TransformError(f"{trial.key}: rate transform needs uniform sampling (resample it first)")
    ratio = Fraction(fs_new / trial.fs).limit_denominator(1000)
    up, down = ratio.numerator, ratio.denominator
    fs_out = trial.fs * up / down
    n_out = int(np.floor((trial.n - 1) * up / down)) + 1

    def rs(x):
        return resample_poly(x, up, down, axis=0, padtype="line")[:n_out]

    t_new = trial.t[0] + np.arange(n_out) / fs_out
    t_new = t_new[t_new <= trial.t[-1] + 1e-9]
    n_out = len(t_new)
    q_new = _interp_quat(trial.t, trial.quat_ref, t_new)
    nearest = np.clip(np.rint((t_new - trial.t[0]) * trial.fs).astype(int), 0, trial.n - 1)
    return trial.replace(t=t_new, fs=fs_out, gyr=rs(trial.gyr), acc=rs(trial.acc),
                         mag=None if trial.mag is None else rs(trial.mag), quat_ref=q_new,
                         eval_mask=trial.eval_mask[nearest])


def _apply_one(trial: Trial, spec: str) -> Trial:
    name, v = parse_transform(spec)
    rng = _rng(trial, spec)
    n = trial.n
    if name == "rate":
        return resample(trial, v)
    if name == "copy":
        return trial
    if name in ("gyro_bias", "acc_bias"):
        field = "gyr" if name == "gyro_bias" else "acc"
        bias = v * rng.choice([-1.0, 1.0], size=3)
        return trial.replace(**{field: getattr(trial, field) + bias})
    if name in ("gyro_noise", "acc_noise"):
        field = "gyr" if name == "gyro_noise" else "acc"
        return trial.replace(**{field: getattr(trial, field) + rng.normal(scale=v, size=(n, 3))})
    if name == "gyro_clip":
        return trial.replace(gyr=np.clip(trial.gyr, -v, v))
    if name == "drop":
        keep = np.ones(n, bool)
        target = int(round(v * n))
        while (~keep).sum() < target:
            length = int(rng.integers(5, 51))
            start = int(rng.integers(1, max(2, n - length - 1)))
            keep[start:start + length] = False
        keep[0] = keep[-1] = True
        return trial.replace(t=trial.t[keep], gyr=trial.gyr[keep], acc=trial.acc[keep],
                             mag=None if trial.mag is None else trial.mag[keep], quat_ref=trial.quat_ref[keep],
                             eval_mask=trial.eval_mask[keep])
    if name == "jitter":
        dt_min = float(np.min(np.diff(trial.t)))
        noise = np.clip(rng.normal(scale=v, size=n), -0.45 * dt_min, 0.45 * dt_min)
        return trial.replace(t=trial.t + noise)
    if name == "mag_disturbance":
        if trial.mag is None:
            raise TransformError(f"{trial.key}: mag_disturbance needs a magnetometer")
        valid = np.all(np.isfinite(trial.quat_ref), axis=1)
        k = np.arange(n)
        on = (k >= int(0.4 * n)) & (k < int(0.6 * n)) & valid
        direction = Q.normalize(rng.normal(size=3))
        extra = np.zeros((n, 3))
        extra[on] = Q.rotate(Q.conj(trial.quat_ref[on]), v * direction)
        return trial.replace(mag=trial.mag + extra)
    raise AssertionError(name)  # parse_transform only returns known names


def apply_transforms(trial: Trial, specs: tuple[str, ...] | list[str]) -> Trial:
    """Apply transforms in order; ``meta["transforms"]`` lists them."""
    if not specs:
        return trial
    out = trial
    for spec in specs:
        try:
            out = _apply_one(out, spec)
        except TransformError:
            raise
        except ValueError as exc:
            raise TransformError(f"{trial.key}: transform {spec!r} failed: {exc}") from exc
    meta = dict(out.meta)
    meta["transforms"] = list(meta.get("transforms", [])) + list(specs)
    return out.replace(meta=meta)
