"""``imubench.run``: plan, check the cache, execute, write the run directory.

The CLI's ``imubench run`` is a thin layer over :func:`run`; notebooks call it directly.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import shlex
import signal
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from ..core.errors import UsageError
from ..datasets.base import get_dataset
from ..estimators.base import estimator_class
from .execute import cached_row, failed_row
from .executors import EXECUTORS, ExecutorLost, default_jobs, execute
from .plan import EstimatorSpec, Job, parse_estimator_list, plan_jobs
from .provenance import environment
from .rundir import ESTIMATES, estimate_path, order_columns, read_manifest, write_jobs, write_manifest, write_metrics
from .store import ResultCache, default_cache_dir

__all__ = ["RunConfig", "RunInterrupted", "run", "run_config", "load_params_file"]


class RunInterrupted(KeyboardInterrupt):
    """The run stopped before every job finished (SIGINT, SIGTERM, the Dask scheduler lost, no
    workers within ``--timeout``); finished rows are written, the manifest says ``interrupted``
    and ``imubench run --resume run_dir`` finishes it."""

    def __init__(self, run_dir: Path, reason: str, done: int, total: int, signum: int | None = None):
        super().__init__(reason)
        self.run_dir, self.reason, self.done, self.total, self.signum = run_dir, reason, done, total, signum

    @property
    def resume_command(self) -> str:
        return f"imubench run --resume {shlex.quote(str(self.run_dir))}"

    def __str__(self) -> str:
        return (f"run interrupted ({self.reason}): {self.done} of {self.total} jobs finished and kept in "
                f"{self.run_dir}; finish it with: {self.resume_command}")


class _Signalled(KeyboardInterrupt):
    """SIGTERM (or SIGINT) arrived: raised in the main thread by the handler of :func:`_stop_on_signals`."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def _stop_on_signals():
    """Turn SIGTERM and SIGINT into :class:`_Signalled` while jobs run (main thread only), so the
    executor stops its workers and the run is marked interrupted."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise _Signalled(signum)

    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)

@dataclass
class RunConfig:
    """Everything that defines a run (stored in the manifest; ``--resume`` rebuilds from it)."""

    estimators: list[str]
    datasets: list[str]
    trials: str | None = None
    data_root: str | None = None
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    executor: str = "process"
    jobs: int | None = None
    scheduler: str | None = None
    cache: bool = True
    cache_dir: str | None = None
    save_estimates: bool = False
    timeout: float | None = None
    transforms: list[list[str]] = field(default_factory=list)


def load_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Parameters from a JSON file ``{"estimator": {"param": value, ...}, ...}`` (as written by
    ``imubench tune --save``; a top-level ``"params"`` key is accepted too)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UsageError(f"{path}: cannot read parameter file: {exc}") from exc
    if isinstance(data, dict) and isinstance(data.get("params"), dict):
        data = data["params"]
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise UsageError(f"{path}: expected {{\"estimator\": {{\"param\": value}}}}")
    return {k.lower(): v for k, v in data.items()}


def _run_id(config: RunConfig) -> str:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    digest = hashlib.sha1(json.dumps(asdict(config), sort_keys=True, default=str).encode()).hexdigest()[:6]
    return f"{stamp}-{digest}"


def _fingerprints(jobs: list[Job]) -> dict[str, str]:
    """Content hash per trial (planner side; adapters hash files without loading where they can)."""
    out: dict[str, str] = {}
    adapters: dict[tuple, Any] = {}
    for job in jobs:
        ref = job.trial
        if ref.key in out:
            continue
        akey = (ref.dataset, ref.data_root)
        if akey not in adapters:
            adapters[akey] = get_dataset(ref.dataset, ref.data_root)
        try:
            base = adapters[akey].fingerprint(ref.name)
        except Exception:  # noqa: BLE001 - the worker reports the loading error for this trial
            out[ref.key] = ""
            continue
        if ref.transforms:
            import inspect

            from .. import transforms as tmod
            src = inspect.getsource(tmod)
            base = hashlib.sha256(f"{base}|{ref.transforms}|{src}".encode()).hexdigest()
        out[ref.key] = base
    return out


def _estimator_info(specs: list[EstimatorSpec]) -> dict[str, Any]:
    info = {}
    for s in specs:
        cls = estimator_class(s.name)
        est = cls(**s.param_dict)
        token = getattr(est, "cache_token", None)
        info[s.label] = {"name": s.name, "class": f"{cls.__module__}.{cls.__qualname__}", "params": s.param_dict,
                         "tags": cls.tags.as_dict(), "tuning": cls.tuning,
                         "checkpoint": token() if callable(token) else None}
    return info


def run_config(config: RunConfig, out: str | Path | None = None, results_dir: str | Path = "results",
               command: list[str] | None = None, progress: Callable[[int, int, int], None] | None = None,
               log: Callable[[dict], None] | None = None, resumed: list | None = None) -> pd.DataFrame:
    """Run a :class:`RunConfig`; returns the metrics (one row per job), ``df.attrs["run_dir"]`` set.

    ``progress(done, total, failed)`` is called as jobs finish; ``log(row)`` once per job.
    A job that fails (raises, NaN or non-unit output, timeout) is a row with ``status="failed"``
    and the reason in ``error``; the run goes on.
    """
    if config.executor not in EXECUTORS:
        raise UsageError(f"unknown executor '{config.executor}'; valid executors: {', '.join(EXECUTORS)}")
    jobs = plan_jobs(config.estimators, config.datasets, config.trials, config.data_root, config.params,
                     config.timeout, config.save_estimates, [tuple(c) for c in config.transforms] or None)
    if not jobs:
        raise UsageError(f"no trials selected: datasets {config.datasets}, trials {config.trials!r}")
    run_dir = Path(out) if out else Path(results_dir) / _run_id(config)
    run_dir.mkdir(parents=True, exist_ok=True)
    # With --no-cache nothing is read from the shared cache, but finished jobs still land in a
    # run-local one, so an interrupted run can be resumed.
    cache_dir = (config.cache_dir or str(default_cache_dir())) if config.cache else str(run_dir / ".cache")
    specs = list(dict.fromkeys(j.estimator for j in jobs))
    fingerprints = _fingerprints(jobs)
    manifest = {
        "imubench_run": 1,
        "run_id": run_dir.name,
        "status": "running",
        "started": _dt.datetime.now().isoformat(timespec="seconds"),
        "command": command if command is not None else sys.argv,
        "resumed": resumed or [],
        "config": asdict(config),
        "environment": environment(),
        "estimators": _estimator_info(specs),
        "trials": fingerprints,
        "seeds": {"synthetic": "per trial, see trial meta (imubench.datasets.synthetic.SEED + index)"},
        "n_jobs": len(jobs),
    }
    write_manifest(run_dir, manifest)
    write_jobs(run_dir, (j.as_dict() for j in jobs))

    t0 = time.perf_counter()
    rows: dict[str, dict] = {}
    cache = ResultCache(cache_dir) if cache_dir else None
    pending: list[Job] = []
    for job in jobs:
        saved = not job.save_estimate or estimate_path(run_dir, job.trial.dataset, job.trial.name,
                                                       job.job_id).is_file()
        usable = cache is not None and saved and fingerprints[job.trial.key]
        hit = cached_row(job, cache, fingerprints[job.trial.key]) if usable else None
        if hit is not None:
            rows[job.job_id] = hit
        else:
            pending.append(job)
    groups: dict[str, list[Job]] = {}
    for job in pending:
        groups.setdefault(job.trial.key, []).append(job)
    context = {"cache_dir": cache_dir, "fingerprints": fingerprints,
               "estimates_dir": str(run_dir / ESTIMATES) if config.save_estimates else None}

    def report(new_rows):
        for r in new_rows:
            rows[r["job_id"]] = r
            if log:
                log(r)
        if progress:
            progress(len(rows), len(jobs), sum(r["status"] == "failed" for r in rows.values()))

    report(list(rows.values()))
    stream = execute(config.executor, list(groups.values()), context, jobs=config.jobs,
                     scheduler=config.scheduler, timeout=config.timeout)
    try:
        with _stop_on_signals():
            for group_rows in stream:
                report(group_rows)
    except (KeyboardInterrupt, ExecutorLost) as exc:
        stream.close()  # stops the workers
        signum = getattr(exc, "signum", signal.SIGINT if isinstance(exc, KeyboardInterrupt) else None)
        reason = signal.Signals(signum).name if signum else str(exc)
        kept = [rows[j.job_id] for j in jobs if j.job_id in rows]
        if kept:
            write_metrics(run_dir, order_columns(pd.DataFrame(kept)))
        manifest.update(status="interrupted", interrupted_by=reason, jobs_done=len(kept),
                        finished=_dt.datetime.now().isoformat(timespec="seconds"))
        write_manifest(run_dir, manifest)
        raise RunInterrupted(run_dir, reason, len(kept), len(jobs), signum) from None
    finally:
        stream.close()
    for job in jobs:  # a worker that died takes its jobs with it: never lose a row silently
        if job.job_id not in rows:
            rows[job.job_id] = failed_row(job, "no result returned by the executor (worker lost)")
    df = pd.DataFrame([rows[j.job_id] for j in jobs])
    df = order_columns(df)
    write_metrics(run_dir, df)
    manifest.update(status="complete", finished=_dt.datetime.now().isoformat(timespec="seconds"),
                    wall_s=round(time.perf_counter() - t0, 3), jobs_failed=int((df["status"] == "failed").sum()),
                    jobs_cached=int(df["cached"].sum()))
    write_manifest(run_dir, manifest)
    df.attrs["run_dir"] = str(run_dir)
    return df


def run(estimators: list[str] | str, datasets: list[str] | str, trials: str | None = None,
        data_root: str | None = None, params: dict[str, dict[str, Any]] | None = None,
        executor: str | None = None, jobs: int | None = None, scheduler: str | None = None, cache: bool = True,
        cache_dir: str | None = None, save_estimates: bool = False, timeout: float | None = None,
        out: str | Path | None = None, results_dir: str | Path = "results", resume: str | Path | None = None,
        transforms: list[list[str]] | None = None, **kwargs: Any) -> pd.DataFrame:
    """Run every estimator on every selected trial; one metrics row per job.

    ``estimators``: registered names (``"madgwick,vqf"`` or a list); ``datasets``: specs like
    ``"synthetic"`` or ``"broad:test"``; ``trials``: a glob on trial names; ``params``:
    ``{"madgwick": {"beta": 0.05}}``. ``resume``: a run directory to finish (its manifest's
    configuration is reused; finished jobs come from the cache). ``transforms``: chains of trial
    transforms (``[["rate=50"], ["rate=100"]]``), each trial runs once per chain. The run
    directory is in ``df.attrs["run_dir"]``. ``executor`` (default ``"process"``), ``jobs`` and
    ``scheduler`` given with ``resume`` replace the run's (a new cluster; they change no number).
    """
    if resume is not None:
        manifest = read_manifest(resume)
        config = RunConfig(**manifest["config"])
        where = {"executor": executor, "jobs": jobs, "scheduler": scheduler}
        for key, value in where.items():
            if value is not None:
                setattr(config, key, value)
        resumed_with = kwargs.pop("command", None) or sys.argv
        return run_config(config, out=_absolute(resume), command=manifest.get("command"),
                          resumed=list(manifest.get("resumed", [])) + [resumed_with], **kwargs)
    config = RunConfig(
        estimators=parse_estimator_list(estimators),
        datasets=[d for d in (datasets.split(",") if isinstance(datasets, str) else datasets) if d.strip()],
        trials=trials, data_root=_absolute(data_root), params=params or {},
        executor=executor or "process", jobs=jobs or (default_jobs() if executor != "serial" else 1),
        scheduler=scheduler,
        cache=cache, cache_dir=_absolute(cache_dir), save_estimates=save_estimates,
        timeout=timeout, transforms=[list(c) for c in transforms or []])
    return run_config(config, out=_absolute(out), results_dir=Path(results_dir).resolve(), **kwargs)


def _absolute(path: str | Path | None) -> str | None:
    """An absolute path, resolved here: a worker (a Dask worker elsewhere) has another working directory."""
    return str(Path(path).expanduser().resolve()) if path else None
