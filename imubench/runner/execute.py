"""Running jobs inside a worker: load the trial once, run each estimator, score it, isolate failures.

Everything here runs in whichever process the executor chose (the main process, a pool worker
or a Dask worker); trials are loaded by the worker from their :class:`TrialRef`, never shipped.
"""
from __future__ import annotations

import json
import math
import signal
import threading
import time
import traceback
from collections import OrderedDict
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..core.atomic import atomic_write_with
from ..core.checks import all_finite, row_norms
from ..core.fastmetrics import evaluate_fast
from ..core.metrics import METRICS
from ..core.plugins import load_plugins
from ..core.trial import Trial
from ..datasets.base import dataset_class, get_dataset
from ..datasets.config import catalogs_in_use, entry_catalog
from ..datasets.consistency import blocking_reason, data_warnings
from ..datasets.trialcache import cached_trial
from ..estimators.base import Estimator, EstimatorTags, get_estimator, list_estimators, register_estimator
from .plan import Job, TrialRef
from .provenance import code_version
from .rundir import COLUMNS, STATUS_OK
from .store import ResultCache

__all__ = ["run_jobs", "load_trial", "JobTimeout", "failed_row", "cached_row", "cached_result_problem",
           "CACHE_WRITE_ERROR", "prepare_worker"]

UNIT_TOL = 1e-6
#: a row's field (never a column) saying its result could not be written to the cache, and why
CACHE_WRITE_ERROR = "_cache_write_error"
_TRIALS: OrderedDict[tuple, Trial] = OrderedDict()
_MAX_TRIALS = 2


class JobTimeout(Exception):
    """A job ran past its ``--timeout``."""


def load_trial(ref: TrialRef) -> Trial:
    """Load a trial in this worker (a small LRU cache keeps the last few), its physical data
    checks in ``meta["data_checks"]`` (:func:`~imubench.datasets.consistency.annotate`)."""
    cat = entry_catalog(ref.dataset)  # one name may be a different dataset in another catalogue
    key = (ref.dataset, ref.name, ref.data_root, ref.transforms, ref.options, str(cat.path) if cat else None)
    if key in _TRIALS:
        _TRIALS.move_to_end(key)
        return _TRIALS[key]
    if ref.transforms:
        from ..transforms import apply_transforms
        trial = apply_transforms(load_trial(TrialRef(ref.dataset, ref.name, ref.data_root, options=ref.options)),
                                 ref.transforms)
    else:
        trial = cached_trial(get_dataset(ref.dataset, ref.data_root, dict(ref.options)), ref.name, annotated=True)
    _TRIALS[key] = trial
    while len(_TRIALS) > _MAX_TRIALS:
        _TRIALS.popitem(last=False)
    return trial


@contextmanager
def _time_limit(seconds: float | None):
    """Interrupt the block after ``seconds`` (SIGALRM; only possible in a process's main thread)."""
    usable = seconds and hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not usable:
        yield
        return

    def handler(signum, frame):
        raise JobTimeout(f"exceeded --timeout of {seconds:g} s")

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _check_estimate(q: np.ndarray) -> str | None:
    """Why an estimate (N, 4) cannot be scored (non-finite rows, not unit-norm), or None; one
    pass per check where the estimate is fine (:mod:`imubench.core.checks`)."""
    if not all_finite(q):
        finite = np.all(np.isfinite(q), axis=1)
        if not np.all(finite):
            return f"estimate has {int((~finite).sum())} non-finite rows (first at sample {int(np.argmax(~finite))})"
    dev = np.abs(row_norms(q) - 1.0)
    if dev.max() > UNIT_TOL:
        return f"estimate is not unit-norm: max ||q|-1| = {dev.max():.3g} at sample {int(np.argmax(dev))}"
    return None


def _base_row(job: Job) -> dict[str, Any]:
    return {
        "job_id": job.job_id,
        "dataset": job.trial.dataset,
        "trial": job.trial.name,
        "transform": ";".join(job.trial.transforms),
        "estimator": job.estimator.label,
        "estimator_name": job.estimator.name,
        "params": json.dumps(job.estimator.param_dict, sort_keys=True, default=str),
    }


def cache_key(job: Job, est: Estimator, fingerprint: str, adapter: type | None = None) -> str:
    """The job's content address: estimator, parameters, code version (package code, declared
    package versions, the adapter), checkpoint content (``cache_token``) and the trial's data.
    ``adapter``: the trial's adapter class, when the caller looked it up already."""
    token = getattr(est, "cache_token", None)
    adapter = adapter or dataset_class(job.trial.dataset)
    version = code_version(est, adapter) + (f":{token()}" if callable(token) else "")
    return ResultCache.key(job.estimator.name, job.estimator.param_dict, version, fingerprint)


#: the types of a cached result's fields (the run-directory columns); the required ones
_RESULT_FIELDS = {c.name: c.dtype for c in COLUMNS}
_REQUIRED = ("status", "error", *METRICS, "n_eval", "duration_s")


def cached_result_problem(result: dict[str, Any]) -> str | None:
    """Why a cached result cannot be a row (not a success, a field missing or of the wrong type), or None."""
    if result.get("status") != STATUS_OK or result.get("error"):
        return f"status {result.get('status')!r}: only successful results are cached"
    for name, dtype in _RESULT_FIELDS.items():
        if name not in result and name not in _REQUIRED:
            continue
        v = result.get(name)
        ok = (isinstance(v, (int, float)) and not isinstance(v, bool) if dtype is float
              else isinstance(v, int) and not isinstance(v, bool) if dtype is int else isinstance(v, dtype))
        if not ok:
            got = "missing" if name not in result else type(v).__name__
            return f"field {name!r} is {got}, expected {dtype.__name__}"
    return None


def cached_row(job: Job, cache: ResultCache, fingerprint: str, est: Estimator | None = None,
               adapter: type | None = None) -> dict[str, Any] | None:
    """The job's row from the cache, or None (checked by the planner, so no worker is needed).
    ``est``, ``adapter``: the job's estimator and adapter class, when the caller has them (one
    per setting, one per dataset)."""
    if est is None:
        est = get_estimator(job.estimator.name, **job.estimator.param_dict)
    try:
        key = cache_key(job, est, fingerprint, adapter)
    except (OSError, ValueError):  # e.g. a missing checkpoint: the worker reports it as the job's failure
        return None
    hit = cache.get(key, check=cached_result_problem)
    if hit is None:
        return None
    return {**_base_row(job), **hit, "cached": True, "trial_fingerprint": fingerprint}


def _tag_columns(tags: EstimatorTags, fs: float) -> dict[str, Any]:
    """The metrics row's columns that come from an estimator's tags, on a trial at ``fs`` Hz."""
    return {"family": tags.family, "uses_mag": tags.uses_mag, "estimates_heading": tags.estimates_heading,
            "causal": tags.causal, "lookahead_samples": tags.lookahead_for(fs)}


def _run_one(job: Job, trial: Trial, fingerprint: str, cache: ResultCache | None,
             estimates_dir: Path | None) -> dict[str, Any]:
    """One job, isolated: whatever fails (constructing the estimator, loading its checkpoint,
    estimating, checking, scoring) fails this row alone, with the reason."""
    result: dict[str, Any] = {"heading_valid": trial.heading_valid, "n_samples": trial.n, "fs": trial.fs,
                              "trial_tags": ",".join(trial.tags), "seen_in_training": False,
                              "data_warnings": data_warnings(trial)}
    t0 = time.perf_counter()
    try:
        est = get_estimator(job.estimator.name, **job.estimator.param_dict)
        # the instance's tags, not the class's: a checkpoint's window sets the look-ahead (loads it)
        tags = est.tags
        key = cache_key(job, est, fingerprint) if cache is not None else ""
        result.update(_tag_columns(tags, trial.fs), tuning=est.tuning)
        seen = getattr(est, "seen_trials", None)
        result["seen_in_training"] = bool(callable(seen) and f"{trial.dataset}/{trial.name}" in seen())
        blocked = blocking_reason(trial, tags.uses_mag)
        if blocked:
            raise ValueError(blocked)
        with _time_limit(job.timeout_s):
            q = est.estimate(trial)
        duration = time.perf_counter() - t0
        if job.timeout_s and duration > job.timeout_s:
            raise JobTimeout(f"exceeded --timeout of {job.timeout_s:g} s ({duration:.1f} s)")
        problem = _check_estimate(q)
        if problem:
            raise ValueError(problem)
        result.update({"status": "ok", "error": "", "duration_s": duration, **evaluate_fast(trial, q)})
        if estimates_dir is not None and job.save_estimate:
            def write(tmp: str) -> None:
                with open(tmp, "wb") as fh:  # a file object: numpy adds no ".npz" to its name
                    np.savez_compressed(fh, t=trial.t, quat=q, estimator=job.estimator.label)
            atomic_write_with(estimates_dir / job.trial.dataset / job.trial.name / f"{job.job_id}.npz", write)
    except Exception as exc:  # noqa: BLE001 - failure isolation: any error marks only this cell
        reason = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, (JobTimeout, ValueError)):
            reason += " | " + traceback.format_exc(limit=3).strip().splitlines()[-2].strip()
        result.update({"status": "failed", "error": reason, "duration_s": time.perf_counter() - t0,
                       **{m: math.nan for m in METRICS}})
    row = {**_base_row(job), **result, "cached": False}
    if cache is not None and result["status"] == STATUS_OK:
        problem = cache.put(key, result)  # never raises: a full disk never fails a computed job
        if problem:
            row[CACHE_WRITE_ERROR] = problem  # the runner warns once and drops this field
    return row


def prepare_worker(plugins: list[str] = (), classes: dict[str, str] | None = None) -> None:
    """Make this process know a run's estimators: import its plugins (files or modules) and
    register the classes of estimator instances (``{name: "module:Qualname"}``) not yet known."""
    load_plugins(plugins)
    known = set(list_estimators())
    for name, target in (classes or {}).items():
        if name not in known:
            register_estimator(name, target)


def run_jobs(jobs: list[Job], context: dict[str, Any]) -> list[dict[str, Any]]:
    """Run a group of jobs (normally one trial's) and return one result row per job.

    ``context``: ``cache_dir`` (str or None), ``estimates_dir`` (str or None) and
    ``fingerprints`` ({trial key: content hash}, computed by the planner), ``catalogs`` (the
    run's dataset catalogue files). A trial that cannot be loaded fails all its jobs with the
    loader's message.
    """
    prepare_worker(context.get("plugins", ()), context.get("classes"))
    with catalogs_in_use(context.get("catalogs", [])):
        return _run_jobs(jobs, context)


def _run_jobs(jobs: list[Job], context: dict[str, Any]) -> list[dict[str, Any]]:
    cache = ResultCache(context["cache_dir"]) if context.get("cache_dir") else None
    estimates_dir = Path(context["estimates_dir"]) if context.get("estimates_dir") else None
    fingerprints = context.get("fingerprints", {})
    rows = []
    by_trial: OrderedDict[TrialRef, list[Job]] = OrderedDict()
    for job in jobs:
        by_trial.setdefault(job.trial, []).append(job)
    for ref, group in by_trial.items():
        try:
            trial = load_trial(ref)
        except Exception as exc:  # noqa: BLE001
            rows.extend(failed_row(job, f"loading trial: {type(exc).__name__}: {exc}") for job in group)
            continue
        fingerprint = fingerprints.get(ref.key) or trial.fingerprint()
        for job in group:
            row = _run_one(job, trial, fingerprint, cache, estimates_dir)
            row["trial_fingerprint"] = fingerprint
            rows.append(row)
    return rows


def failed_row(job: Job, reason: str) -> dict[str, Any]:
    """A result row for a job that could not run at all."""
    row = _base_row(job)
    row.update({"status": "failed", "error": reason, "duration_s": 0.0, "cached": False,
                **{m: math.nan for m in METRICS}})
    return row
