"""The run-directory schema: file names, the metrics columns, reading and writing, cell parsing.

A run directory ``results/<run-id>/`` is the only interface between a run and everything that
reads it (``imubench report``, ``check``, ``plot``, ``sweep``, the HTML report). It holds:

- ``metrics.csv`` and ``metrics.parquet``: one row per job, columns :data:`COLUMNS` (in that
  order; unknown extra columns follow);
- ``manifest.json``: :class:`Manifest`, everything needed to reproduce the run;
- ``jobs.jsonl``: the plan, one job per line;
- ``estimates/<dataset>/<trial>/<job_id>.npz`` (``--save-estimates``): ``t`` (s), ``quat``
  (N, 4, sensor -> earth) and ``estimator`` (the column label);
- after ``imubench sweep``: ``sweep.csv``, ``sweep.json`` and ``sweep.md``.

A CSV round trip turns booleans into text and empty cells into NaN; :func:`read_bool`,
:func:`tag_list` and :func:`cell_status` read a cell the same way whatever file it came from.
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Literal, Mapping, TypedDict

import numpy as np
import pandas as pd

from ..core.metrics import METRICS
from .store import atomic_write_text

__all__ = ["METRICS_CSV", "METRICS_PARQUET", "MANIFEST", "JOBS", "ESTIMATES", "SWEEP_CSV", "SWEEP_JSON", "SWEEP_MD",
           "Column", "COLUMNS", "COLUMN_NAMES", "Manifest", "STATUS_OK", "STATUS_FAILED", "CellStatus",
           "CELL_STATUSES", "estimate_path", "order_columns", "write_metrics", "read_metrics", "write_manifest",
           "read_manifest", "write_jobs", "read_run", "read_bool", "tag_list", "cell_status"]

METRICS_CSV = "metrics.csv"
METRICS_PARQUET = "metrics.parquet"
MANIFEST = "manifest.json"
JOBS = "jobs.jsonl"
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
    """``manifest.json``: what ran, with what, on what (``status``: running, interrupted, complete)."""

    imubench_run: int
    run_id: str
    status: str
    started: str
    finished: str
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
    fd, tmp = tempfile.mkstemp(dir=run_dir, prefix=".metrics.", suffix=".parquet.tmp")
    os.close(fd)
    try:
        df.to_parquet(tmp, index=False)
        os.replace(tmp, run_dir / METRICS_PARQUET)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def read_metrics(run_dir: str | os.PathLike) -> pd.DataFrame:
    """The metrics table of a run directory (parquet if present, else CSV)."""
    run_dir = Path(run_dir)
    if (run_dir / METRICS_PARQUET).is_file():
        return pd.read_parquet(run_dir / METRICS_PARQUET)
    if (run_dir / METRICS_CSV).is_file():
        return pd.read_csv(run_dir / METRICS_CSV, keep_default_na=True)
    raise FileNotFoundError(f"{run_dir}: no {METRICS_PARQUET} or {METRICS_CSV}: not a finished imubench run")


def write_manifest(run_dir: str | os.PathLike, manifest: Manifest) -> None:
    """Write ``manifest.json`` atomically (values JSON cannot hold are written as text)."""
    atomic_write_text(Path(run_dir) / MANIFEST, json.dumps(manifest, indent=2, default=str))


def read_manifest(run_dir: str | os.PathLike) -> Manifest:
    """``manifest.json`` of a run directory."""
    path = Path(run_dir) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing manifest: not an imubench run directory")
    with open(path) as fh:
        return json.load(fh)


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
