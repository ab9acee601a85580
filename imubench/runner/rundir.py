"""The run-directory schema: file names, the metrics columns, reading and writing, cell parsing.

A run directory ``results/<run-id>/`` is the only interface between a run and everything that
reads it (``imubench report``, ``check``, ``plot``, ``sweep``, the HTML report). It holds:

- ``metrics.csv`` and ``metrics.parquet``: one row per job, columns :data:`COLUMNS` (in that
  order; unknown extra columns follow);
- ``manifest.json``: :class:`Manifest`, everything needed to reproduce the run;
- ``jobs.jsonl``: the plan, one job per line;
- ``.lock`` while a run writes into it (:func:`lock_run_dir`: who holds it);
- ``estimates/<dataset>/<trial>/<job_id>.npz`` (``--save-estimates``): ``t`` (s), ``quat``
  (N, 4, sensor -> earth) and ``estimator`` (the column label);
- after ``imubench sweep``: ``sweep.csv``, ``sweep.json`` and ``sweep.md``.

A CSV round trip turns booleans into text and empty cells into NaN; :func:`read_bool`,
:func:`tag_list` and :func:`cell_status` read a cell the same way whatever file it came from.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypedDict

import numpy as np

from ..core.atomic import atomic_write_text, atomic_write_with
from ..core.errors import UsageError
from ..core.metrics import METRICS

if TYPE_CHECKING:  # pandas is imported where a table is read: a worker process never needs it
    import pandas as pd

try:
    import fcntl
except ImportError:  # not POSIX: the lock falls back to the recorded PID alone
    fcntl = None  # type: ignore[assignment]

__all__ = ["METRICS_CSV", "METRICS_PARQUET", "MANIFEST", "JOBS", "ESTIMATES", "SWEEP_CSV", "SWEEP_JSON", "SWEEP_MD",
           "Column", "COLUMNS", "COLUMN_NAMES", "Manifest", "STATUS_OK", "STATUS_FAILED", "CellStatus",
           "CELL_STATUSES", "ManifestError", "RunLockedError", "RunLock", "LOCK", "lock_run_dir", "estimate_path",
           "order_columns", "write_metrics", "read_metrics", "write_manifest", "read_manifest", "write_jobs",
           "read_run", "read_bool", "tag_list", "cell_status"]

METRICS_CSV = "metrics.csv"
METRICS_PARQUET = "metrics.parquet"
MANIFEST = "manifest.json"
JOBS = "jobs.jsonl"
LOCK = ".lock"
ESTIMATES = "estimates"
SWEEP_CSV = "sweep.csv"
SWEEP_JSON = "sweep.json"
SWEEP_MD = "sweep.md"

#: ``status`` of a job that produced a checked estimate, and of one that did not
STATUS_OK = "ok"
STATUS_FAILED = "failed"

#: a table cell: a number, n/a (the metric needs heading the estimator or trial lacks), a failed
#: job, or no job for this trial and estimator
CellStatus = Literal["ok", "na", "failed", "missing"]
CELL_STATUSES: tuple[CellStatus, ...] = ("ok", "na", "failed", "missing")


@dataclass(frozen=True)
class Column:
    """One column of ``metrics.csv``: its name, the Python type of a cell, what it holds."""

    name: str
    dtype: type
    doc: str


COLUMNS: tuple[Column, ...] = (
    Column("dataset", str, "registered dataset name"),
    Column("trial", str, "trial name within the dataset"),
    Column("transform", str, "the trial's transform chain joined by ';' ('' = the recording as it is)"),
    Column("estimator", str, "column label: the name plus the parameters that differ from the defaults"),
    Column("status", str, f"'{STATUS_OK}' or '{STATUS_FAILED}'"),
    *(Column(name, float, f"{m.description}, RMSE in {m.unit} (NaN when failed)") for name, m in METRICS.items()),
    Column("heading_offset_deg", float, "heading offset fitted for total_aligned (deg)"),
    Column("n_eval", int, "samples evaluated (eval_mask and a finite reference)"),
    Column("duration_s", float, "wall time of the estimate (s)"),
    Column("cached", bool, "the row came from the result cache"),
    Column("error", str, "why the job failed ('' when ok)"),
    Column("estimator_name", str, "registered estimator name"),
    Column("params", str, "every parameter of the estimator, JSON"),
    Column("family", str, "estimator family tag"),
    Column("uses_mag", bool, "a 9D estimator (reads the magnetometer)"),
    Column("estimates_heading", bool, "the estimator observes heading"),
    Column("causal", bool, "the estimate at t uses no sample after t + look-ahead"),
    Column("lookahead_samples", int, "samples of look-ahead (latency)"),
    Column("tuning", str, "how the estimator's gains were chosen"),
    Column("seen_in_training", bool, "a learned estimator saw this trial in training or validation"),
    Column("heading_valid", bool, "the trial's reference heading is meaningful"),
    Column("n_samples", int, "samples in the trial"),
    Column("fs", float, "the trial's sampling rate (Hz)"),
    Column("trial_tags", str, "the trial's tags joined by ','"),
    Column("data_warnings", str, "the trial's failed physical data checks, 'check: message; …' ('' = none)"),
    Column("trial_fingerprint", str, "content hash of the trial data"),
    Column("job_id", str, "hash of estimator, parameters, trial and transforms"),
)
COLUMN_NAMES: tuple[str, ...] = tuple(c.name for c in COLUMNS)


class Manifest(TypedDict, total=False):
    """``manifest.json``: what ran, with what, on what (``status``: running, interrupted, failed
    — ``error`` says why —, complete); ``notes``: clean-ups made on the way (corrupt cache
    entries ignored, cache writes that failed, a stale lock taken over); ``wall_s`` and
    ``phases_s`` (wall seconds of: ``planning`` — cache look-ups —, then, when jobs were left to
    compute, ``first_result`` — the workers' start and the first trial's jobs — and ``computing``
    — until the last result —, and ``writing`` the tables after it), from the start of the run
    (after the command's imports) to the manifest's last write."""

    imubench_run: int
    run_id: str
    status: str
    started: str
    finished: str
    interrupted_by: str
    command: list[str]
    resumed: list[list[str]]
    config: dict[str, Any]
    environment: dict[str, Any]
    estimators: dict[str, dict[str, Any]]
    trials: dict[str, str]
    seeds: dict[str, str]
    n_jobs: int
    jobs_done: int
    jobs_failed: int
    jobs_cached: int
    wall_s: float
    phases_s: dict[str, float]
    error: str
    notes: list[str]


class ManifestError(UsageError):
    """``manifest.json`` cannot be read as an imubench manifest; the message names the file."""


def estimate_path(run_dir: str | os.PathLike, dataset: str, trial: str, job_id: str) -> Path:
    """Where ``--save-estimates`` puts one job's quaternions."""
    return Path(run_dir) / ESTIMATES / str(dataset) / str(trial) / f"{job_id}.npz"


def order_columns(df: pd.DataFrame) -> pd.DataFrame:
    """The frame with the known columns first, in :data:`COLUMNS` order, then any others."""
    known = [c for c in COLUMN_NAMES if c in df.columns]
    return df[known + [c for c in df.columns if c not in COLUMN_NAMES]]


def write_metrics(run_dir: str | os.PathLike, df: pd.DataFrame) -> None:
    """Write ``metrics.csv`` and ``metrics.parquet`` atomically."""
    run_dir = Path(run_dir)
    atomic_write_text(run_dir / METRICS_CSV, df.to_csv(index=False))
    atomic_write_with(run_dir / METRICS_PARQUET, lambda tmp: df.to_parquet(tmp, index=False))


def read_metrics(run_dir: str | os.PathLike) -> pd.DataFrame:
    """The metrics table of a run directory (parquet if present, else CSV)."""
    import pandas as pd

    run_dir = Path(run_dir)
    if (run_dir / METRICS_PARQUET).is_file():
        return pd.read_parquet(run_dir / METRICS_PARQUET)
    if (run_dir / METRICS_CSV).is_file():
        return pd.read_csv(run_dir / METRICS_CSV, keep_default_na=True)
    raise FileNotFoundError(f"{run_dir}: no {METRICS_PARQUET} or {METRICS_CSV}: not a finished imubench run")


def write_manifest(run_dir: str | os.PathLike, manifest: Manifest) -> None:
    """Write ``manifest.json`` atomically (values JSON cannot hold are written as text)."""
    atomic_write_text(Path(run_dir) / MANIFEST, json.dumps(manifest, indent=2, default=str))


#: the type of each manifest key (``Manifest``'s annotations, as JSON gives them back)
_MANIFEST_TYPES: dict[str, type | tuple[type, ...]] = {
    "imubench_run": int, "run_id": str, "status": str, "started": str, "finished": str, "command": list,
    "resumed": list, "config": dict, "environment": dict, "estimators": dict, "trials": dict, "seeds": dict,
    "n_jobs": int, "jobs_done": int, "jobs_failed": int, "jobs_cached": int, "wall_s": (int, float), "error": str,
    "notes": list, "interrupted_by": str, "phases_s": dict,
}
assert set(_MANIFEST_TYPES) == set(Manifest.__annotations__)


def read_manifest(run_dir: str | os.PathLike) -> Manifest:
    """``manifest.json`` of a run directory; :class:`ManifestError` when it is not one (truncated,
    not JSON, not an object, an unknown key or a value of the wrong type)."""
    path = Path(run_dir) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing manifest: not an imubench run directory")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise ManifestError(f"{path}: cannot read the manifest: {exc.strerror or exc}") from exc
    except (UnicodeDecodeError, ValueError) as exc:
        raise ManifestError(f"{path}: not a valid manifest (truncated or not JSON: {exc})") from exc
    if not isinstance(data, dict):
        raise ManifestError(f"{path}: not a valid manifest (a JSON {type(data).__name__}, expected an object)")
    unknown = sorted(set(data) - set(_MANIFEST_TYPES))
    if unknown:
        raise ManifestError(f"{path}: unknown manifest key(s) {', '.join(map(repr, unknown))} "
                            f"(written by another imubench version?); known: {', '.join(_MANIFEST_TYPES)}")
    for key, value in data.items():
        want = _MANIFEST_TYPES[key]
        if not isinstance(value, want) or isinstance(value, bool):
            names = "/".join(t.__name__ for t in (want if isinstance(want, tuple) else (want,)))
            raise ManifestError(f"{path}: manifest key {key!r} is a {type(value).__name__}, expected {names}")
    if data.get("imubench_run", 1) != 1:
        raise ManifestError(f"{path}: manifest format {data['imubench_run']!r}, this imubench reads format 1")
    return data  # type: ignore[return-value]


def write_jobs(run_dir: str | os.PathLike, jobs: Iterable[Mapping[str, Any]]) -> None:
    """Write ``jobs.jsonl`` atomically, one job dictionary per line."""
    atomic_write_text(Path(run_dir) / JOBS, "".join(json.dumps(j, default=str) + "\n" for j in jobs))


def read_run(run_dir: str | os.PathLike) -> tuple[pd.DataFrame, Manifest]:
    """A run's metrics table and its manifest (``{}`` when the directory has none)."""
    df = read_metrics(run_dir)
    try:
        return df, read_manifest(run_dir)
    except FileNotFoundError:
        return df, {}


class RunLockedError(UsageError):
    """Another run is writing into this run directory (the message names it: PID, host, command)."""


def _proc_start(pid: int) -> str | None:
    """Start time of process ``pid`` (clock ticks since boot, /proc), None where unknown."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _alive(info: Mapping[str, Any]) -> bool:
    """Whether the process that wrote lock ``info`` still runs (on this host; elsewhere: assumed)."""
    if info.get("host") != platform.node():
        return True
    pid = info.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    start = _proc_start(pid)
    return start is None or info.get("proc_start") in (None, start)  # a reused PID is another process


def _lock_info(fd: int) -> dict[str, Any]:
    try:
        info = json.loads(os.pread(fd, 1 << 16, 0).decode("utf-8"))
    except (OSError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


def _holder(info: Mapping[str, Any]) -> str:
    if not info:
        return "a run that has not written its details yet"
    return (f"PID {info.get('pid')} on {info.get('host')}, started {info.get('started')}"
            + (f" ({' '.join(map(str, info['command']))})" if isinstance(info.get("command"), list) else ""))


@dataclass
class RunLock:
    """A held run-directory lock; ``note`` says whose stale lock it took over ("" if none)."""

    path: Path
    fd: int
    note: str = ""

    def release(self) -> None:
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        os.close(self.fd)


def lock_run_dir(run_dir: str | os.PathLike, command: list[str] | None = None) -> RunLock:
    """Lock a run directory for one run (``.lock``: an ``flock`` plus who holds it).

    A directory another live run holds raises :class:`RunLockedError` naming it; the lock of a
    process that is gone (``kill -9``, a lost machine) is taken over, with a note.
    """
    path = Path(run_dir) / LOCK
    for _ in range(10):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            locked: bool | None = None
            if fcntl is not None:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    locked = True
                except BlockingIOError:
                    locked = False
                except OSError:  # a file system without flock: the recorded PID decides
                    locked = None
            previous = _lock_info(fd)
            if locked is False or (locked is None and previous and _alive(previous)):
                raise RunLockedError(f"{run_dir} is in use by another imubench run: {_holder(previous)}; wait "
                                     f"for it to finish or choose another --out (if that run is gone, delete {path})")
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # its holder released it between our open and our flock: start again
                os.close(fd)
                continue
            note = f"took over the stale lock of {_holder(previous)}: that process is gone" if previous else ""
            info = {"pid": os.getpid(), "host": platform.node(), "proc_start": _proc_start(os.getpid()),
                    "started": _dt.datetime.now().isoformat(timespec="seconds"), "command": list(command or [])}
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(info).encode(), 0)
            os.fsync(fd)
            return RunLock(path, fd, note)
        except BaseException:
            os.close(fd)
            raise
    raise RunLockedError(f"{run_dir}: could not take the run lock {path} (other runs keep taking it)")


def read_bool(v: Any) -> bool:
    """A boolean cell: ``True``/``"true"``/``"1"``/``"yes"`` -> True; NaN, None, anything else -> False."""
    if isinstance(v, str):
        return v.strip().lower() in ("true", "1", "yes")
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return False
    return bool(v)


def tag_list(value: Any) -> list[str]:
    """The ``trial_tags`` cell as a list (comma-joined text, a sequence, or NaN/None -> [])."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return []
    if isinstance(value, (list, tuple, np.ndarray)):
        return [str(v) for v in value if str(v)]
    return [t.strip() for t in str(value).split(",") if t.strip()]


def cell_status(row: Mapping[str, Any], metric: str) -> CellStatus:
    """One row's cell for ``metric``: ``failed`` (the job failed), ``na`` (a heading metric for an
    estimator or trial without heading, or no finite value) or ``ok``."""
    if row["status"] != STATUS_OK:
        return "failed"
    if METRICS[metric].needs_heading and not (read_bool(row.get("estimates_heading", False))
                                              and read_bool(row.get("heading_valid", True))):
        return "na"
    v = row.get(metric)
    return "ok" if v is not None and np.isfinite(float(v)) else "na"
