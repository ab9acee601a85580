"""``imubench datasets verify``: load every trial of a dataset and list what is wrong with it.

Checks per trial (each a :class:`Problem` with a severity):

- ``load``: the trial cannot be loaded (error; the command exits 1);
- ``checksum``: a file differs from the published one (sha256 or git blob id in ``datasets.toml``; error);
- ``reference_gaps``: NaN spans of the reference (count, longest, share of evaluated samples);
- ``time_gaps``: intervals longer than twice the median sample period;
- ``duplicates`` / ``cleanup``: rows the adapter dropped (duplicates, an unterminated last line),
  and repeated (stale) gyroscope samples while turning;
- ``gyro_clipping``: plateaus at the extreme gyroscope value (saturation);
- ``quat_norm``: reference quaternions in the file that are not unit (normalised on load);
- ``reference_consistency``: the reference disagrees with the gyroscope or accelerometer;
- the physical checks of :mod:`imubench.datasets.consistency` (flat-lined sensors, gravity at rest,
  sampling rate, a long time gap, spikes, the gyroscope against the reference's own angular rate,
  the reference's "up" against gravity): each failed one is an error (the command exits 1).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.trial import Trial
from .base import DatasetAdapter, get_dataset
from .config import dataset_entry
from .consistency import physics_findings
from .readers import sha256_file

__all__ = ["Problem", "TrialReport", "verify_dataset", "verify_trial", "gyro_clipping", "nan_spans"]

SEVERITIES = ("info", "warning", "error")


@dataclass(frozen=True)
class Problem:
    check: str
    severity: str
    message: str


@dataclass
class TrialReport:
    """The outcome for one trial: ``loaded`` False means it could not be read at all."""

    name: str
    loaded: bool
    problems: list[Problem] = field(default_factory=list)
    n: int | None = None
    duration_s: float | None = None
    fs: float | None = None

    @property
    def failed(self) -> bool:
        return any(p.severity == "error" for p in self.problems)

    @property
    def worst(self) -> str:
        levels = [SEVERITIES.index(p.severity) for p in self.problems]
        return SEVERITIES[max(levels)] if levels else "ok"


def nan_spans(missing: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` index ranges of consecutive True values."""
    edges = np.flatnonzero(np.diff(np.r_[0, missing.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=False))


def gyro_clipping(gyr: np.ndarray, *, min_level: float = 1.0, tol: float = 0.005, min_run: int = 5,
                  ratio: float = 15.0) -> list[dict[str, Any]]:
    """Saturation plateaus per axis and sign in a gyroscope series (N, 3), rad/s.

    A plateau is a run of at least ``min_run`` samples within ``tol`` (relative) of the axis's
    extreme value ``L`` (|L| ≥ ``min_level``), entered much faster than it changes inside: the
    mean step over the 3 samples before the run exceeds ``ratio`` times the mean step inside.
    A smooth peak of a sine enters its ±0.5 % band at about twice its in-band step, a clipped
    signal at tens to hundreds of times it (real RepoIMU saturation: 13–1300; the
    smooth peaks and tap spikes of all BROAD trials: ≤ 10.5). Returns ``[{"axis", "level", "runs", "samples"}]``.
    """
    out = []
    for ax in range(gyr.shape[1]):
        for sign in (1.0, -1.0):
            x = sign * gyr[:, ax]
            level = float(np.max(x))
            if level < min_level:
                continue
            near = x >= level * (1.0 - tol)
            runs = samples = 0
            for s, e in nan_spans(near):
                if e - s < min_run or s < 1:
                    continue
                inside = float(np.mean(np.abs(np.diff(x[s:e]))))
                before = float(np.mean(np.abs(np.diff(x[max(0, s - 3):s + 1]))))
                if before > ratio * max(inside, 1e-9 * level):
                    runs += 1
                    samples += e - s
            if runs:
                out.append({"axis": "xyz"[ax], "level": sign * level, "runs": runs, "samples": samples})
    return out


def check_checksums(adapter: DatasetAdapter, files: list[Path]) -> list[Problem]:
    """Compare ``files`` with ``[datasets.NAME.checksums]`` (sha256) and ``[datasets.NAME.git_blobs]``
    (git blob ids), paths relative to the dataset folder."""
    from .readers import git_blob_sha1

    entry = dataset_entry(adapter.name)
    sums = entry.get("checksums", {})
    blobs = entry.get("git_blobs", {})
    out = []
    for p in files:
        try:
            rel = Path(p).resolve().relative_to(adapter.path.resolve()).as_posix()
        except ValueError:
            continue
        blob = blobs.get(rel)
        got_blob = git_blob_sha1(Path(p)) if blob and Path(p).is_file() else blob
        if got_blob != blob:
            out.append(Problem("checksum", "error", f"{rel}: git blob {got_blob[:12]}… differs from the published "
                                                    f"file's {blob[:12]}… (modified or corrupted copy)"))
        want = sums.get(rel)
        if want and Path(p).is_file():
            got = sha256_file(p)
            if got != want:
                out.append(Problem("checksum", "error", f"{rel}: sha256 {got[:12]}… differs from the published "
                                                        f"file's {want[:12]}… (modified or corrupted copy)"))
    return out


def verify_trial(trial: Trial) -> list[Problem]:
    """Data-quality problems of a loaded trial (the ``load`` and ``checksum`` checks excepted)."""
    probs: list[Problem] = []
    q = trial.quat_ref
    missing = ~np.all(np.isfinite(q), axis=1)
    meta_ref = trial.meta.get("reference", {}) if isinstance(trial.meta.get("reference"), dict) else {}
    if missing.all():
        probs.append(Problem("reference_gaps", "warning", "no reference at all (trial usable for sensor checks only)"))
    elif missing.any():
        spans = nan_spans(missing)
        s0, e0 = max(spans, key=lambda se: se[1] - se[0])
        longest = e0 - s0
        longest_s = float(trial.t[e0 - 1] - trial.t[s0]) + 1.0 / trial.fs
        ev = trial.eval_mask
        share = float(missing[ev].mean()) if ev.any() else 0.0
        sev = "warning" if share > 0.10 else "info"
        probs.append(Problem("reference_gaps", sev, f"{int(missing.sum())} samples without reference in {len(spans)} "
                             f"spans (longest {longest} samples, {longest_s:.2f} s); {share:.1%} of evaluated samples"))
    dt = np.diff(trial.t)
    med = float(np.median(dt))
    gaps = dt > 2.0 * med
    if gaps.any():
        probs.append(Problem("time_gaps", "warning" if gaps.sum() > 0.01 * len(dt) else "info",
                             f"{int(gaps.sum())} intervals > 2× the median period {med * 1e3:.2f} ms "
                             f"(longest {dt.max() * 1e3:.1f} ms)"))
    cleanup = trial.meta.get("cleanup", {})
    dropped = {k: v for k, v in cleanup.items() if "dropped" in k and v}
    if dropped:
        check = "duplicates" if any("duplicate" in k or "repeated" in k for k in dropped) else "cleanup"
        sev = "warning" if any("repeated" in k or "unterminated" in k for k in dropped) else "info"
        probs.append(Problem(check, sev, "dropped on load: " + ", ".join(f"{k.replace('_', ' ')} = {v}"
                                                                         for k, v in dropped.items())))
    # a sample equal to the previous one on all axes while turning (> 0.1 rad/s) is a repeat,
    # not quantisation at rest
    stale = np.all(trial.gyr[1:] == trial.gyr[:-1], axis=1) & (np.linalg.norm(trial.gyr[1:], axis=1) > 0.1)
    if stale.sum() > max(2, 0.002 * trial.n):
        probs.append(Problem("duplicates", "warning", f"{int(stale.sum())} gyroscope samples repeat the previous one "
                             "exactly while turning (stale samples)"))
    for c in gyro_clipping(trial.gyr):
        probs.append(Problem("gyro_clipping", "warning", f"gyr_{c['axis']} saturates at {c['level']:+.3f} rad/s: "
                             f"{c['samples']} samples in {c['runs']} plateaus"))
    dev = meta_ref.get("norm_max_dev")
    if dev is not None and dev > 1e-3:
        probs.append(Problem("quat_norm", "warning", f"reference quaternions in the file are not unit: max "
                             f"| |q| − 1 | = {dev:.2e} (normalised on load)"))
    norms = np.linalg.norm(q[~missing], axis=1)
    if len(norms) and np.max(np.abs(norms - 1)) > 1e-6:
        dev = np.max(np.abs(norms - 1))
        probs.append(Problem("quat_norm", "error", f"loaded reference not unit (max dev {dev:.2e})"))
    cons = meta_ref.get("consistency") or {}
    rr, gr, gd = cons.get("rate_rms_rad_s"), cons.get("gyro_rms_rad_s"), cons.get("gravity_deg_median")
    if rr is not None and gr and np.isfinite(rr) and rr > 0.5 * gr:
        probs.append(Problem("reference_consistency", "warning", "reference angular rate differs from the gyroscope by "
                             f"{rr:.3f} rad/s RMS (gyro RMS {gr:.3f} rad/s)"))
    if gd is not None and np.isfinite(gd) and gd > 5.0:
        probs.append(Problem("reference_consistency", "warning", f"reference 'up' differs from measured gravity by "
                             f"{gd:.1f}° (median)"))
    if meta_ref.get("independent") is False:
        probs.append(Problem("reference_consistency", "info", "reference is not independent of the IMU under test"))
    for f in physics_findings(trial):
        what = {"all": " (jobs on this trial fail)", "mag": " (9D jobs on this trial fail)"}.get(f.blocks, "")
        probs.append(Problem(f.check, "error", f.message + what))
    return probs


def verify_dataset(name: str, data_root: str | os.PathLike | None = None, pattern: str | None = None,
                   checksums: bool = True, options: dict | None = None) -> list[TrialReport]:
    """Load every trial of dataset ``name`` (matching glob ``pattern``; adapter ``options``
    changed, see :func:`~imubench.datasets.base.get_dataset`) and report its problems."""
    adapter = get_dataset(name, data_root, options)
    reports = []
    for tname in adapter.trials(None, pattern):
        rep = TrialReport(name=tname, loaded=False)
        if checksums:
            try:
                rep.problems += check_checksums(adapter, adapter.trial_files(tname))
            except (OSError, ValueError, KeyError) as exc:
                rep.problems.append(Problem("checksum", "warning", f"could not check: {exc}"))
        try:
            trial = adapter.load_trial(tname)
        except (ValueError, OSError, KeyError) as exc:
            rep.problems.insert(0, Problem("load", "error", f"{type(exc).__name__}: {exc}"))
            reports.append(rep)
            continue
        rep.loaded, rep.n, rep.duration_s, rep.fs = True, trial.n, trial.duration, trial.fs
        rep.problems += verify_trial(trial)
        reports.append(rep)
    return reports
