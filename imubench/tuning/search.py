"""Grid search over an estimator's parameters on a set of trials, and four ways to pick gains.

For every setting of the grid and every trial the per-trial RMSE (deg) is computed once;
the strategies then only index that table:

- ``default``: the estimator's default parameters (what an untuned comparison uses);
- ``tagp``: the best common setting, minimising the mean over trials (BROAD's "TAGP",
  trial-agnostic good parameters) — what ``--save`` stores;
- ``per_trial``: each trial's own optimum, an unattainable lower bound (it tunes on the test);
- ``loto``: leave-one-trial-out cross-validation — for each trial, the TAGP of all *other*
  trials, scored on the held-out trial: an honest estimate of tuned performance on unseen data.

Ties go to the first setting in grid order (as ``numpy.argmin`` and BROAD's code).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.errors import UsageError
from ..core.fastmetrics import FAST_METRICS, grid_metrics
from ..core.metrics import METRICS, evaluate
from ..core.parallel import grid_threads, map_threads
from ..core.trial import Trial
from ..estimators.base import get_estimator
from .grid import expand

__all__ = ["STRATEGIES", "STRATEGY_TITLES", "TuneResult", "grid_search", "default_metric", "reported_metrics"]

STRATEGIES = ("default", "tagp", "per_trial", "loto")
STRATEGY_TITLES = {
    "default": "(a) default parameters",
    "tagp": "(b) best common setting over the trials (TAGP)",
    "per_trial": "(c) per-trial optimum (a lower bound: tuned on the trial itself)",
    "loto": "(d) leave-one-trial-out cross-validated setting",
}
#: memory for the blocks of estimates (P × N × 4 float64) of a grid run at one time (shared by the
#: trials that run at once)
BLOCK_BYTES = 256 * 2**20


def reported_metrics(estimator, trials: Sequence[Trial]) -> tuple[str, ...]:
    """Metrics that mean something for this estimator on these trials (tags decide)."""
    if estimator.tags.estimates_heading and all(t.heading_valid for t in trials):
        return ("total", "heading", "inclination")
    return ("inclination", "total_aligned")


def default_metric(estimator, trials: Sequence[Trial]) -> str:
    """``total`` for heading-estimating (9D) estimators on ENU references, else ``inclination``."""
    return reported_metrics(estimator, trials)[0]


def _nanargmin(x: np.ndarray) -> int | None:
    x = np.where(np.isfinite(x), x, np.inf)
    return None if not np.isfinite(x).any() else int(np.argmin(x))


@dataclass
class TuneResult:
    """Per-trial errors of every grid setting, and the four strategies' choices."""

    estimator: str
    fixed: dict[str, Any]
    axes: dict[str, list[Any]]
    settings: list[dict[str, Any]]
    trials: list[str]
    metric: str
    metrics: tuple[str, ...]
    errors: np.ndarray            # (P, T, M) deg, metrics in the order of `metrics`
    default_params: dict[str, Any]
    default_errors: np.ndarray    # (T, M) deg
    elapsed_s: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def _m(self) -> int:
        return self.metrics.index(self.metric)

    def mean_over_trials(self, exclude: int | None = None) -> np.ndarray:
        """Mean of the selection metric over trials (optionally without one), per setting (P,)."""
        e = self.errors[:, :, self._m]
        if exclude is not None:
            e = np.delete(e, exclude, axis=1)
        with np.errstate(invalid="ignore"):
            return e.mean(axis=1) if e.shape[1] else np.full(len(self.settings), np.nan)

    def choice(self, strategy: str) -> list[int | None]:
        """Per trial, the index into ``settings`` that the strategy picks (None: defaults, or none)."""
        n = len(self.trials)
        if strategy == "default":
            return [None] * n
        if strategy == "tagp":
            return [_nanargmin(self.mean_over_trials())] * n
        if strategy == "per_trial":
            return [_nanargmin(self.errors[:, j, self._m]) for j in range(n)]
        if strategy == "loto":
            return [_nanargmin(self.mean_over_trials(exclude=j)) if n > 1 else None for j in range(n)]
        raise UsageError(f"unknown strategy {strategy!r}; strategies: {', '.join(STRATEGIES)}")

    def setting(self, index: int | None) -> dict[str, Any]:
        return dict(self.settings[index]) if index is not None else {}

    def best_params(self) -> dict[str, Any]:
        """The TAGP setting with the fixed parameters: what ``--save`` writes."""
        idx = self.choice("tagp")[0]
        if idx is None:
            raise UsageError(f"{self.estimator}: every grid setting failed; nothing to save")
        return {**self.fixed, **self.settings[idx]}

    def table(self, strategy: str) -> list[dict[str, Any]]:
        """Per-trial rows: trial, the chosen grid values, each reported metric; then a mean row."""
        rows = []
        picks = self.choice(strategy)
        for j, (trial, idx) in enumerate(zip(self.trials, picks, strict=True)):
            row: dict[str, Any] = {"trial": trial}
            if strategy == "default":
                vals = self.default_errors[j]
                row.update({a: self.default_params.get(a) for a in self.axes})
            elif idx is None:
                vals = np.full(len(self.metrics), np.nan)
                row.update({a: None for a in self.axes})
            else:
                vals = self.errors[idx, j]
                row.update(self.settings[idx])
            row.update({m: float(v) for m, v in zip(self.metrics, vals, strict=True)})
            rows.append(row)
        mean = {"trial": "mean"}
        mean.update({a: "" for a in self.axes})
        for m in self.metrics:
            with np.errstate(invalid="ignore"):
                mean[m] = float(np.mean([r[m] for r in rows]))
        rows.append(mean)
        return rows

    def summary(self) -> list[dict[str, Any]]:
        """One row per strategy: its setting (when common) and the mean of each metric."""
        out = []
        for s in STRATEGIES:
            mean = self.table(s)[-1]
            picks = set(self.choice(s))
            if s == "default":
                setting = ", ".join(f"{a}={self.default_params.get(a)}" for a in self.axes)
            elif len(picks) == 1 and None not in picks:
                setting = ", ".join(f"{k}={v}" for k, v in self.settings[next(iter(picks))].items())
            else:
                setting = "per trial"
            out.append({"strategy": STRATEGY_TITLES[s], "setting": setting,
                        **{m: mean[m] for m in self.metrics}})
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly: grid, per-trial errors of every setting, strategy choices."""
        return {
            "estimator": self.estimator, "fixed": self.fixed, "axes": self.axes, "metric": self.metric,
            "metrics": list(self.metrics), "trials": self.trials, "settings": self.settings,
            "errors_deg": {m: self.errors[:, :, i].tolist() for i, m in enumerate(self.metrics)},
            "default_params": self.default_params,
            "default_errors_deg": {m: self.default_errors[:, i].tolist() for i, m in enumerate(self.metrics)},
            "choices": {s: self.choice(s) for s in STRATEGIES}, "best_params": self.best_params(),
            "elapsed_s": self.elapsed_s, **self.meta,
        }


def _errors(trial: Trial, q: np.ndarray, metrics: tuple[str, ...]) -> np.ndarray:
    """(P, M) RMSE for estimates (P, N, 4); compiled for the standard metrics."""
    if set(metrics) <= set(FAST_METRICS):
        full = grid_metrics(q, trial.quat_ref, trial.eval_mask, metrics)
        return full[:, [FAST_METRICS.index(m) for m in metrics]]
    out = np.full((len(q), len(metrics)), np.nan)
    for i, qi in enumerate(q):
        if np.all(np.isfinite(qi)):
            r = evaluate(trial, qi)
            out[i] = [r[m] for m in metrics]
    return out


def grid_search(estimator: str, trials: Sequence[Trial], axes: Mapping[str, Sequence[Any]],
                metric: str | None = None, fixed: Mapping[str, Any] | None = None,
                progress: Callable[[int, int, str], None] | None = None) -> TuneResult:
    """Evaluate every setting of ``axes`` (see :func:`imubench.tuning.grid.expand`) on every trial.

    ``fixed``: parameters held constant (e.g. ``{"legacy_c": True}``); ``metric``: the selection
    metric (default: :func:`default_metric`); ``progress(i, n, trial_key)`` after each trial.
    """
    t0 = time.perf_counter()
    fixed = dict(fixed or {})
    est = get_estimator(estimator, **fixed)
    axes = {k: list(v) for k, v in axes.items()}
    overlap = set(axes) & set(fixed)
    if overlap:
        raise UsageError(f"parameter(s) both fixed and on the grid: {', '.join(sorted(overlap))}")
    est.check_param_names(axes, est.name)
    problems = [p for k, values in {**axes, **{k: [v] for k, v in fixed.items()}}.items() for v in values
                for p in est.check_param_values({k: v})[1]]
    if problems:  # the declared ranges (``param_spec``), before any trial is run
        raise UsageError(f"estimator '{est.name}': " + "; ".join(dict.fromkeys(problems)))
    if not trials:
        raise UsageError("no trials to tune on")
    metrics = reported_metrics(est, trials)
    metric = metric or metrics[0]
    if metric not in METRICS:
        raise UsageError(f"unknown metric {metric!r}; metrics: {', '.join(METRICS)}")
    if METRICS[metric].needs_heading and not (est.tags.estimates_heading and all(t.heading_valid for t in trials)):
        raise UsageError(f"metric '{metric}' needs a heading, but estimator '{est.name}' does not estimate one or "
                         f"a trial's reference has none; use inclination or total_aligned")
    if metric not in metrics:
        metrics = (metric,) + metrics
    settings = expand(axes)
    errors = np.full((len(settings), len(trials), len(metrics)), np.nan)
    default_errors = np.full((len(trials), len(metrics)), np.nan)
    # the defaults ride along as one more setting of the same call (a grid kernel gives every
    # setting the bits of its own estimate(), tested), so a block is one kernel and one metric pass
    runs = list(settings) + [{}]
    # an estimator whose grid work releases the GIL runs whole trials on the grid threads (the
    # largest first), each trial's settings in one thread (core.parallel.map_threads): the same bits
    threads = grid_threads() if est.grid_threads_safe and len(trials) > 1 else 1
    order = sorted(range(len(trials)), key=lambda j: -trials[j].n) if threads > 1 else list(range(len(trials)))

    def one(j: int) -> None:
        tr = trials[j]
        block = max(1, int(BLOCK_BYTES // (min(threads, len(trials)) * tr.n * 32)))
        for a in range(0, len(runs), block):
            q = est.estimate_grid([tr], runs[a:a + block])[0]
            e = _errors(tr, q, metrics)
            b = min(a + block, len(settings))
            errors[a:b, j] = e[:b - a]
            if a + block >= len(runs):
                default_errors[j] = e[-1]

    finished = []

    def done(i: int, j: int, _: None) -> None:
        finished.append(j)
        if progress:
            progress(len(finished), len(trials), trials[j].key)

    map_threads(one, order, threads, done)
    return TuneResult(estimator=est.name, fixed=fixed, axes=axes, settings=settings, trials=[t.key for t in trials],
                      metric=metric, metrics=metrics, errors=errors, default_params=est.get_params(),
                      default_errors=default_errors, elapsed_s=time.perf_counter() - t0)
