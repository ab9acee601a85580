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
import warnings
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..core.codehash import hash_memo
from ..core.errors import UsageError
from ..core.names import canonical_name
from ..core.plugins import load_plugins, plugin_specs
from ..core.registry import class_target
from ..datasets.base import dataset_class, get_dataset
from ..datasets.config import catalogs_in_use, user_catalog_paths
from ..estimators.base import Estimator, estimator_class, get_estimator, list_estimators, register_estimator
from .execute import CACHE_WRITE_ERROR, cached_row, failed_row, prepare_worker
from .executors import EXECUTORS, ExecutorLost, default_jobs, execute, start_method, start_pool_server
from .plan import EstimatorSpec, Job, canonical_label, parse_estimator_list, plan_jobs
from .provenance import environment
from .rundir import (
    ESTIMATES,
    MANIFEST,
    Manifest,
    ManifestError,
    estimate_path,
    lock_run_dir,
    order_columns,
    read_manifest,
    write_jobs,
    write_manifest,
    write_metrics,
)
from .store import ResultCache, default_cache_dir

if TYPE_CHECKING:  # imported where the metrics table is built: a run with jobs to compute
    import pandas as pd  # imports it while the workers start (cli/run.py: _preloading)

__all__ = ["RunConfig", "RunInterrupted", "run", "run_config", "load_params_file", "estimator_items",
           "ResultsWriteError", "RunNotice"]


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
    #: plugin files and modules (``--plugin``, ``$IMUBENCH_PLUGINS``), imported by every worker
    plugins: list[str] = field(default_factory=list)
    #: classes of estimator instances given to :func:`run`: name -> ``"module:Qualname"``
    classes: dict[str, str] = field(default_factory=dict)
    catalogs: list[str] = field(default_factory=list)  # the dataset catalogues beyond the built-in one
    #: adapter options changed for this run, by dataset (``--dataset-option NAME.KEY=VALUE``)
    dataset_options: dict[str, dict[str, Any]] = field(default_factory=dict)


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
    return {canonical_label(k): v for k, v in data.items()}


def _run_id(config: RunConfig) -> str:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    digest = hashlib.sha1(json.dumps(asdict(config), sort_keys=True, default=str).encode()).hexdigest()[:6]
    return f"{stamp}-{digest}"


class _Adapters:
    """One adapter per (dataset, data root, dataset options) of a run's jobs, made on first use
    (the options are part of a trial's fingerprint: CatalogAdapter.fingerprint)."""

    def __init__(self):
        self._made: dict[tuple, Any] = {}

    def __call__(self, ref: Any) -> Any:
        key = (ref.dataset, ref.data_root, ref.options)
        if key not in self._made:
            self._made[key] = get_dataset(ref.dataset, ref.data_root, dict(ref.options))
        return self._made[key]


def _fingerprints(jobs: list[Job]) -> dict[str, str]:
    """Data hash per trial (planner side; adapters hash files without loading where they can),
    with the transform chain for a transformed trial; no code (see ``DatasetAdapter.fingerprint``)."""
    out: dict[str, str] = {}
    adapter = _Adapters()
    for job in jobs:
        ref = job.trial
        if ref.key in out:
            continue
        made = adapter(ref)   # a dataset that cannot be opened stops the run here, with its error
        try:
            base = made.fingerprint(ref.name)
        except Exception:  # noqa: BLE001 - the worker reports the loading error for this trial
            out[ref.key] = ""
            continue
        if ref.transforms:  # the chain, not the transforms' code (that is the code version's)
            base = hashlib.sha256(f"{base}|{ref.transforms}".encode()).hexdigest()
        out[ref.key] = base
    return out


def _trial_sizes(jobs: list[Job]) -> dict[str, int]:
    """Bytes of each trial's files (0 where the adapter names none): a trial's cost, roughly."""
    out: dict[str, int] = {}
    adapter = _Adapters()
    for job in jobs:
        ref = job.trial
        if ref.key in out:
            continue
        try:
            out[ref.key] = sum(Path(p).stat().st_size for p in adapter(ref).trial_files(ref.name))
        except Exception:  # noqa: BLE001 - the worker reports what is wrong with this trial
            out[ref.key] = 0
    return out


def _estimator_info(specs: list[EstimatorSpec]) -> dict[str, Any]:
    info = {}
    for s in specs:
        cls = estimator_class(s.name)
        est = cls(**s.param_dict)
        token = getattr(est, "cache_token", None)
        try:
            checkpoint = token() if callable(token) else None
        except (OSError, ValueError) as exc:  # its jobs fail with the reason
            checkpoint = f"unreadable: {exc}"
        try:
            tags = est.tags  # the instance's: a checkpoint's window sets the look-ahead
        except Exception:  # noqa: BLE001 - an unloadable checkpoint fails its jobs, with the reason
            tags = cls.tags
        info[s.label] = {"name": s.name, "class": f"{cls.__module__}.{cls.__qualname__}", "params": s.param_dict,
                         "tags": tags.as_dict(), "tuning": cls.tuning, "packages": list(cls.packages),
                         "checkpoint": checkpoint}
    return info


class ResultsWriteError(UsageError):
    """A file of the run directory could not be written (a full or read-only disk); the message
    names the file and how to finish the run."""


class RunNotice(UserWarning):
    """A clean-up a run made on its way (also recorded in the manifest's ``notes``)."""


def _warn(message: str) -> None:
    warnings.warn(message, RunNotice, stacklevel=3)


def run_config(config: RunConfig, out: str | Path | None = None, results_dir: str | Path = "results",
               command: list[str] | None = None, progress: Callable[[int, int, int], None] | None = None,
               log: Callable[[dict], None] | None = None, resumed: list | None = None,
               notice: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Run a :class:`RunConfig`; returns the metrics (one row per job), ``df.attrs["run_dir"]`` set.

    ``progress(done, total, failed)`` is called as jobs finish; ``log(row)`` once per job;
    ``notice(message)`` for each clean-up on the way (default: a :class:`RunNotice` warning).
    A job that fails (raises, NaN or non-unit output, timeout) is a row with ``status="failed"``
    and the reason in ``error``; the run goes on. The run directory is locked while the run
    writes into it (:func:`~imubench.runner.rundir.lock_run_dir`); a file of it that cannot be
    written raises :class:`ResultsWriteError` with the manifest marked ``failed``.
    """
    if config.executor not in EXECUTORS:
        raise UsageError(f"unknown executor '{config.executor}'; valid executors: {', '.join(EXECUTORS)}")
    if config.executor == "process":
        start_method()  # a wrong $IMUBENCH_START_METHOD is refused before the run directory is made
    prepare_worker(config.plugins, config.classes)
    with catalogs_in_use(config.catalogs):
        return _run_config(config, out, results_dir, command, progress, log, resumed, notice)


def _run_config(config: RunConfig, out, results_dir, command, progress, log, resumed,
                notice) -> pd.DataFrame:
    jobs = plan_jobs(config.estimators, config.datasets, config.trials, config.data_root, config.params,
                     config.timeout, config.save_estimates, [tuple(c) for c in config.transforms] or None,
                     config.dataset_options)
    if not jobs:
        raise UsageError(f"no trials selected: datasets {config.datasets}, trials {config.trials!r}")
    run_dir = Path(out) if out else Path(results_dir) / _run_id(config)
    command = command if command is not None else sys.argv
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        lock = lock_run_dir(run_dir, command)
    except OSError as exc:
        raise ResultsWriteError(f"cannot write the run directory {run_dir}: {exc.strerror or exc}; nothing ran") \
            from exc
    try:
        return _run_locked(config, jobs, run_dir, command, progress, log, resumed, notice or _warn, lock.note)
    finally:
        lock.release()


def _run_locked(config: RunConfig, jobs: list[Job], run_dir: Path, command: list[str],
                progress: Callable[[int, int, int], None] | None, log: Callable[[dict], None] | None,
                resumed: list | None, notice: Callable[[str], None], lock_note: str) -> pd.DataFrame:
    # With --no-cache nothing is read from the shared cache, but finished jobs still land in a
    # run-local one, so an interrupted run can be resumed.
    cache_dir = (config.cache_dir or str(default_cache_dir())) if config.cache else str(run_dir / ".cache")
    specs = list(dict.fromkeys(j.estimator for j in jobs))
    fingerprints = _fingerprints(jobs)
    # the cache first: at the first job to compute the pool's fork server starts (start_pool_server)
    t0 = time.perf_counter()
    rows: dict[str, dict] = {}
    cache = ResultCache(cache_dir) if cache_dir else None
    pending: list[Job] = []
    estimators: dict[EstimatorSpec, Estimator] = {}  # one instance per setting for the cache keys
    adapters: dict[str, type] = {}  # one adapter class per dataset
    for job in jobs:
        saved = not job.save_estimate or estimate_path(run_dir, job.trial.dataset, job.trial.name,
                                                       job.job_id).is_file()
        usable = cache is not None and saved and fingerprints[job.trial.key]
        if usable and job.estimator not in estimators:
            estimators[job.estimator] = get_estimator(job.estimator.name, **job.estimator.param_dict)
        if usable and job.trial.dataset not in adapters:
            adapters[job.trial.dataset] = dataset_class(job.trial.dataset)
        hit = (cached_row(job, cache, fingerprints[job.trial.key], estimators[job.estimator],
                          adapters[job.trial.dataset]) if usable else None)
        if hit is not None:
            rows[job.job_id] = hit
        else:
            if not pending and config.executor == "process":
                start_pool_server()  # its imports overlap the rest of the lookups and the manifest
            pending.append(job)
    manifest: Manifest = {
        "imubench_run": 1,
        "run_id": run_dir.name,
        "status": "running",
        "started": _dt.datetime.now().isoformat(timespec="seconds"),
        "command": command,
        "resumed": resumed or [],
        "config": asdict(config),
        "environment": environment(),
        "estimators": _estimator_info(specs),
        "trials": fingerprints,
        "seeds": {"synthetic": "per trial, see trial meta (imubench.datasets.synthetic.SEED + index)"},
        "n_jobs": len(jobs),
        "notes": [],
    }
    hash_memo().save()  # the data and checkpoint hashes, for the next run

    def note(message: str) -> None:
        manifest["notes"].append(message)
        notice(message)

    def save(write: Callable[..., None], *args: Any, ran: bool = True) -> None:
        """Write one file of the run directory; on failure mark the manifest failed and raise."""
        try:
            write(*args)
        except OSError as exc:
            where = exc.filename or run_dir
            msg = f"cannot write {where}: {exc.strerror or exc}"
            manifest.update(status="failed", error=msg)
            try:
                write_manifest(run_dir, manifest)
                marked = f"the run is marked failed in {run_dir / MANIFEST}"
            except OSError as exc2:
                marked = f"the manifest could not be marked failed either ({exc2.strerror or exc2})"
            then = (f"; free space or make it writable, then finish it with `imubench run --resume {run_dir}`"
                    if ran else "; nothing ran")
            raise ResultsWriteError(f"{msg}; {marked}{then}") from exc

    if lock_note:
        note(lock_note)
    save(write_manifest, run_dir, manifest, ran=False)
    save(write_jobs, run_dir, (j.as_dict() for j in jobs), ran=False)

    if cache is not None and cache.problems:
        n = len(cache.problems)
        note(f"{n} corrupt cache {'entry' if n == 1 else 'entries'} ignored and recomputed: {cache.problems[0]}"
             + (f" (and {n - 1} more)" if n > 1 else ""))
    groups: dict[str, list[Job]] = {}
    for job in pending:
        groups.setdefault(job.trial.key, []).append(job)
    # longest first (trial bytes x jobs), so no worker is left with a long trial at the end
    sizes = _trial_sizes(pending)
    order = sorted(groups.values(), key=lambda g: -sizes.get(g[0].trial.key, 0) * len(g))
    context = {"cache_dir": cache_dir, "fingerprints": fingerprints, "plugins": config.plugins,
               "classes": config.classes, "catalogs": config.catalogs,
               "estimates_dir": str(run_dir / ESTIMATES) if config.save_estimates else None}
    uncached: list[str] = []

    def report(new_rows):
        for r in new_rows:
            problem = r.pop(CACHE_WRITE_ERROR, None)
            if problem:
                if not uncached:
                    note(f"the result cache cannot be written ({problem}): results are not cached, the run goes on")
                uncached.append(r["job_id"])
            rows[r["job_id"]] = r
            if log:
                log(r)
        if progress:
            progress(len(rows), len(jobs), sum(r["status"] == "failed" for r in rows.values()))

    report(list(rows.values()))
    t_pool = time.perf_counter()
    phases = {"planning": t_pool - t0}
    stream = execute(config.executor, order, context, jobs=config.jobs,
                     scheduler=config.scheduler, timeout=config.timeout)
    try:
        with _stop_on_signals():
            for group_rows in stream:
                phases.setdefault("first_result", time.perf_counter() - t_pool)
                report(group_rows)
    except (KeyboardInterrupt, ExecutorLost) as exc:
        stream.close()  # stops the workers
        signum = getattr(exc, "signum", signal.SIGINT if isinstance(exc, KeyboardInterrupt) else None)
        reason = signal.Signals(signum).name if signum else str(exc)
        kept = [rows[j.job_id] for j in jobs if j.job_id in rows]
        if kept:
            import pandas as pd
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
    if uncached:
        manifest["notes"].append(f"{len(uncached)} computed result(s) could not be written to the cache")
    t_last = time.perf_counter()
    if order:
        phases["computing"] = t_last - t_pool
    import pandas as pd

    df = pd.DataFrame([rows[j.job_id] for j in jobs])
    df = order_columns(df)
    save(write_metrics, run_dir, df)
    t_end = time.perf_counter()
    phases["writing"] = t_end - t_last
    manifest.update(status="complete", finished=_dt.datetime.now().isoformat(timespec="seconds"),
                    wall_s=round(t_end - t0, 3), phases_s={k: round(v, 3) for k, v in phases.items()},
                    jobs_failed=int((df["status"] == "failed").sum()), jobs_cached=int(df["cached"].sum()))
    save(write_manifest, run_dir, manifest)
    df.attrs["run_dir"] = str(run_dir)
    df.attrs["cache_dir"] = cache_dir if config.cache else None  # the shared cache (plots are kept there too)
    return df


def _importable(cls: type) -> bool:
    """Whether a fresh worker process can import ``cls`` by module and name (not a class of an
    interactive session or one defined inside a function)."""
    main = sys.modules.get("__main__")
    return "<locals>" not in cls.__qualname__ and not (cls.__module__ == "__main__"
                                                       and not getattr(main, "__file__", None))


def estimator_items(estimators: list[str | Estimator] | str,
                    params: dict[str, dict[str, Any]] | None = None
                    ) -> tuple[list[str], dict[str, dict[str, Any]], dict[str, str], list[str]]:
    """Names, labels and :class:`Estimator` instances -> (labels, parameters by label, classes
    of the instances by name, instance classes a worker process cannot import).

    An instance runs under its class's registered name (the class is registered under
    ``cls.name``, else its lower-case class name, when it is not yet); its parameters that
    differ from the defaults become the label's parameters; a second instance of one class is
    ``NAME@2``, and so on."""
    if isinstance(estimators, (str, Estimator)):
        estimators = [estimators] if isinstance(estimators, Estimator) else parse_estimator_list(estimators)
    params = {canonical_label(k): dict(v) for k, v in (params or {}).items()}
    items: list[str] = []
    classes: dict[str, str] = {}
    local: list[str] = []
    for e in estimators:
        if not isinstance(e, Estimator):
            items.append(canonical_label(e))
            continue
        cls = type(e)
        name = canonical_name(cls.name or cls.__name__)
        if name not in list_estimators():
            register_estimator(name)(cls)
        elif estimator_class(name) is not cls:
            raise UsageError(f"{cls.__qualname__} instance: the name '{name}' belongs to "
                             f"{class_target(estimator_class(name))}; give {cls.__qualname__} its own `name`")
        if _importable(cls):
            classes[name] = class_target(cls)
        elif cls.__qualname__ not in local:
            local.append(cls.__qualname__)
        label, n = name, 1
        while label in items:
            n += 1
            label = f"{name}@{n}"
        items.append(label)
        defaults = cls.param_defaults()
        changed = {k: v for k, v in e.get_params().items() if defaults.get(k, object()) != v}
        if changed:
            params[label] = {**changed, **params.get(label, {})}
    return items, params, classes, local


def _config_from_manifest(resume: str | Path, manifest: Manifest) -> RunConfig:
    """The :class:`RunConfig` a manifest recorded; :class:`ManifestError` naming the file if it holds none."""
    path = Path(resume) / MANIFEST
    cfg = manifest.get("config")
    names = {f.name for f in fields(RunConfig)}
    if not isinstance(cfg, dict):
        raise ManifestError(f"{path}: the manifest has no run configuration ('config'): cannot resume")
    unknown, missing = sorted(set(cfg) - names), [k for k in ("estimators", "datasets") if k not in cfg]
    if unknown or missing:
        raise ManifestError(f"{path}: the run configuration has "
                            + "; ".join(([f"unknown key(s) {', '.join(map(repr, unknown))}"] if unknown else [])
                                        + ([f"no {' or '.join(missing)}"] if missing else []))
                            + f" (written by another imubench version?); known: {', '.join(sorted(names))}")
    for key in ("estimators", "datasets"):
        if not isinstance(cfg[key], list) or not all(isinstance(v, str) for v in cfg[key]):
            raise ManifestError(f"{path}: the run configuration's {key!r} is not a list of names: {cfg[key]!r}")
    return RunConfig(**cfg)


def run(estimators: list[str | Estimator] | str, datasets: list[str] | str, trials: str | None = None,
        data_root: str | None = None, params: dict[str, dict[str, Any]] | None = None,
        executor: str | None = None, jobs: int | None = None, scheduler: str | None = None, cache: bool = True,
        cache_dir: str | None = None, save_estimates: bool = False, timeout: float | None = None,
        out: str | Path | None = None, results_dir: str | Path = "results", resume: str | Path | None = None,
        transforms: list[list[str]] | None = None, plugins: list[str] | None = None,
        catalogs: list[str] | None = None, dataset_options: dict[str, dict[str, Any]] | None = None,
        **kwargs: Any) -> pd.DataFrame:
    """Run every estimator on every selected trial; one metrics row per job.

    ``estimators``: registered names or labelled variants (``"madgwick,madgwick@tuned"`` or a
    list), or :class:`~imubench.estimators.Estimator` instances (``[MyFilter(gain=0.2),
    "madgwick"]``); ``datasets``: specs like ``"synthetic"`` or ``"broad:test"``; ``trials``: a
    glob on trial names; ``params``: by label, ``{"madgwick@tuned": {"beta": 0.05}}``.
    ``resume``: a run directory to finish (its manifest's configuration is reused, its plugins
    imported; finished jobs come from the cache). ``transforms``: chains of trial transforms
    (``[["rate=50"], ["rate=100"]]``), each trial runs once per chain. ``plugins``: files or
    modules to import first (plus ``$IMUBENCH_PLUGINS``). ``dataset_options``: adapter options by
    dataset, ``{"euroc": {"subtract_bias": True}}`` (recorded in the manifest; they change the
    trials' fingerprints, so the cache keys). The run directory is in
    ``df.attrs["run_dir"]``. Instances of classes a worker process cannot import (defined in an
    interactive session or a function) run in this process (a warning says so).
    ``executor`` (default ``"process"``), ``jobs`` and ``scheduler`` given with ``resume``
    replace the run's (a new cluster; they change no number).
    """
    if resume is not None:
        manifest = read_manifest(resume)
        config = _config_from_manifest(resume, manifest)
        where = {"executor": executor, "jobs": jobs, "scheduler": scheduler}
        for key, value in where.items():
            if value is not None:
                setattr(config, key, value)
        resumed_with = kwargs.pop("command", None) or sys.argv
        return run_config(config, out=_absolute(resume), command=manifest.get("command"),
                          resumed=list(manifest.get("resumed", [])) + [resumed_with], **kwargs)
    plugin_list = load_plugins(plugin_specs(plugins or ()))
    items, params, classes, local = estimator_items(estimators, params)
    if local and executor != "serial":
        warnings.warn(f"{', '.join(local)}: defined where worker processes cannot import it (an interactive "
                      f"session or a function); running in this process (executor='serial')", stacklevel=2)
        executor, jobs = "serial", 1
    config = RunConfig(
        estimators=items,
        datasets=[d for d in (datasets.split(",") if isinstance(datasets, str) else datasets) if d.strip()],
        trials=trials, data_root=_absolute(data_root), params=params or {},
        executor=executor or "process", jobs=jobs or (default_jobs() if executor != "serial" else 1),
        scheduler=scheduler,
        cache=cache, cache_dir=_absolute(cache_dir), save_estimates=save_estimates,
        timeout=timeout, transforms=[list(c) for c in transforms or []], plugins=plugin_list, classes=classes,
        catalogs=[str(Path(c).resolve()) for c in catalogs] if catalogs is not None else user_catalog_paths(),
        dataset_options={k: dict(v) for k, v in (dataset_options or {}).items()})
    return run_config(config, out=_absolute(out), results_dir=Path(results_dir).resolve(), **kwargs)


def _absolute(path: str | Path | None) -> str | None:
    """An absolute path, resolved here: a worker (a Dask worker elsewhere) has another working directory."""
    return str(Path(path).expanduser().resolve()) if path else None
