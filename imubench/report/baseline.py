"""Regression baselines for CI: ``imubench check RUN_DIR --baseline results/baseline.json``.

A baseline stores, per dataset, trial and estimator label, the value of every metric that is
meaningful for that cell (heading metrics only for estimators that observe heading), for
deterministic estimators only (no learned models unless asked: their results depend on a
checkpoint). A check compares a run with it cell by cell and metric by metric:

- ``regression``: the error grew by more than ``max(tolerance·|baseline|, abs_tolerance)``;
- ``improvement``: it shrank by more than that (reported; fails only with ``strict``);
- ``failed``: the job failed; ``missing``: a baseline cell (or metric) has no value in the
  run although its dataset was run; ``new``: a cell or metric the baseline lacks (reported);
- a baseline dataset that the run did not include (e.g. BROAD where its data is absent) is a
  note, and fails only with ``strict``.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..core.atomic import atomic_write_text
from ..core.errors import UsageError
from ..core.metrics import METRICS
from ..datasets.base import FINGERPRINT_SCHEME
from ..runner.rundir import cell_status
from ._text import emit_table

__all__ = ["make_baseline", "check_run", "read_baseline", "write_baseline", "render_check", "CheckResult",
           "BASELINE_VERSION", "DEFAULT_TOLERANCE", "DEFAULT_ABS_TOLERANCE"]

BASELINE_VERSION = 1
DEFAULT_TOLERANCE = 0.05      # relative
DEFAULT_ABS_TOLERANCE = 0.01  # deg: changes smaller than this never count
FAILING = ("regression", "failed", "missing")


def _deterministic(row: pd.Series, tags: dict[str, Any], include_learned: bool) -> bool:
    if "deterministic" in tags:
        return bool(tags["deterministic"])
    return include_learned or str(row.get("family", "")) != "learned"


def make_baseline(df: pd.DataFrame, manifest: dict | None = None, metrics: list[str] | None = None,
                  include_learned: bool = False, previous: dict | None = None,
                  tolerance: float = DEFAULT_TOLERANCE, abs_tolerance: float = DEFAULT_ABS_TOLERANCE) -> dict:
    """A baseline from a run's metrics (and manifest). Datasets of ``previous`` that the run
    did not include are kept as they were (so a run without BROAD's data keeps BROAD's cells)."""
    manifest = manifest or {}
    metrics = list(metrics or METRICS)
    est_info = manifest.get("estimators", {})
    cells: dict[str, dict] = {}
    estimators: dict[str, dict] = {}
    datasets: dict[str, dict] = {}
    skipped: set[str] = set()
    for _, r in df.iterrows():
        label = str(r["estimator"])
        info = est_info.get(label, {})
        if not _deterministic(r, info.get("tags", {}), include_learned):
            skipped.add(label)
            continue
        if r["status"] != "ok":
            continue
        vals = {m: round(float(r[m]), 6) for m in metrics if cell_status(r, m) == "ok"}
        if not vals:
            continue
        cells.setdefault(r["dataset"], {}).setdefault(r["trial"], {})[label] = vals
        datasets.setdefault(r["dataset"], {"trials": {}})["trials"][r["trial"]] = str(r.get("trial_fingerprint") or "")
        estimators[label] = {"name": str(r.get("estimator_name", label)), "params": _params(r, info),
                             "family": str(r.get("family", "")), "tuning": str(r.get("tuning", ""))}
    kept = []
    if previous:
        for ds, trials in previous.get("cells", {}).items():
            if ds in cells or ds in set(df["dataset"]):
                continue
            kept.append(ds)
            cells[ds] = trials
            datasets[ds] = previous.get("datasets", {}).get(ds, {"trials": {}})
            for per in trials.values():
                for label in per:
                    estimators.setdefault(label, previous.get("estimators", {}).get(label, {}))
    env = manifest.get("environment", {})
    return {
        "imubench_baseline": BASELINE_VERSION,
        "created": _dt.datetime.now().isoformat(timespec="seconds"),
        "source": {"run_id": manifest.get("run_id"), "command": manifest.get("command"),
                   "git_commit": env.get("git_commit"), "imubench": env.get("imubench")},
        "tolerance": {"relative": tolerance, "absolute_deg": abs_tolerance},
        "metrics": metrics,
        "fingerprint_scheme": FINGERPRINT_SCHEME,
        "excluded_estimators": sorted(skipped),
        "kept_from_previous": sorted(kept),
        "estimators": dict(sorted(estimators.items())),
        "datasets": {ds: datasets[ds] for ds in sorted(datasets)},
        "cells": {ds: {t: dict(sorted(cells[ds][t].items())) for t in sorted(cells[ds])} for ds in sorted(cells)},
    }


def _params(r: pd.Series, info: dict) -> dict:
    if "params" in info:
        return info["params"]
    try:
        return json.loads(r.get("params") or "{}")
    except (TypeError, ValueError):
        return {}


def read_baseline(path: str | Path) -> dict:
    """Load and check a baseline file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such baseline (create it with `imubench check RUN_DIR --baseline "
                                f"{path} --update`)") from None
    except ValueError as exc:
        raise UsageError(f"{path}: not a JSON baseline: {exc}") from None
    if not isinstance(data, dict) or data.get("imubench_baseline") != BASELINE_VERSION or "cells" not in data:
        raise UsageError(f"{path}: not an imubench baseline (version {BASELINE_VERSION})")
    return data


def write_baseline(path: str | Path, baseline: dict) -> None:
    """Write the baseline JSON (one-space indent, a trailing newline) atomically, world-readable."""
    atomic_write_text(Path(path), json.dumps(baseline, indent=1, ensure_ascii=False) + "\n")
    Path(path).chmod(0o644)


@dataclass
class CheckResult:
    """Findings of a check (one row per cell and metric, or per collapsed group) and notes."""

    findings: pd.DataFrame
    notes: list[str] = field(default_factory=list)
    tolerance: float = DEFAULT_TOLERANCE
    abs_tolerance: float = DEFAULT_ABS_TOLERANCE
    n_compared: int = 0
    strict: bool = False
    not_run: list[str] = field(default_factory=list)

    def count(self, kind: str) -> int:
        return int((self.findings["kind"] == kind).sum()) if len(self.findings) else 0

    @property
    def failed(self) -> bool:
        kinds = FAILING + (("improvement",) if self.strict else ())
        return any(self.count(k) for k in kinds) or (self.strict and bool(self.not_run))

    def summary(self) -> str:
        tol = f"tolerance {self.tolerance:.0%} of the baseline value (at least {self.abs_tolerance:g} deg)"
        counts = ", ".join(f"{self.count(k)} {k}" for k in ("regression", "improvement", "failed", "missing", "new"))
        verdict = "FAILED" if self.failed else "passed"
        return f"check {verdict}: {self.n_compared} values compared; {counts}; {tol}"


COLUMNS = ["kind", "dataset", "trial", "estimator", "metric", "baseline", "value", "delta", "relative", "detail"]


def check_run(df: pd.DataFrame, baseline: dict, tolerance: float | None = None, abs_tolerance: float | None = None,
              manifest: dict | None = None, strict: bool = False) -> CheckResult:
    """Compare a run's metrics with a baseline (see the module docstring for the rules)."""
    tol_cfg = baseline.get("tolerance", {})
    tol = DEFAULT_TOLERANCE if tolerance is None else tolerance
    tol = tol_cfg.get("relative", tol) if tolerance is None else tol
    atol = tol_cfg.get("absolute_deg", DEFAULT_ABS_TOLERANCE) if abs_tolerance is None else abs_tolerance
    metrics = [m for m in baseline.get("metrics", list(METRICS)) if m in METRICS]
    cells = baseline["cells"]
    run_datasets = set(df["dataset"]) if len(df) else set()
    by_key = {(r["dataset"], r["trial"], r["estimator"]): r for _, r in df.iterrows()}
    found: list[dict] = []
    notes: list[str] = []
    n_compared = 0

    def add(kind, ds, trial, est, metric="", base=np.nan, value=np.nan, detail=""):
        delta = value - base if np.isfinite(base) and np.isfinite(value) else np.nan
        rel = delta / abs(base) if np.isfinite(delta) and base else np.nan
        found.append(dict(kind=kind, dataset=ds, trial=trial, estimator=est, metric=metric, baseline=base,
                          value=value, delta=delta, relative=rel, detail=detail))

    not_run = sorted(ds for ds in cells if ds not in run_datasets)
    for ds in not_run:
        n = sum(len(m) for per in cells[ds].values() for m in per.values())
        notes.append(f"dataset '{ds}' is in the baseline but not in this run: {n} values not checked"
                     + (" (fails with --strict)" if not strict else ""))
    for ds in sorted(set(cells) & run_datasets):
        # estimators wholly absent from this dataset in the run: one finding each
        run_labels = {k[2] for k in by_key if k[0] == ds}
        base_labels = sorted({e for per in cells[ds].values() for e in per})
        for est in base_labels:
            if est not in run_labels:
                n = sum(1 for per in cells[ds].values() if est in per)
                add("missing", ds, "*", est, detail=f"estimator not in this run ({n} baseline trials)")
        for trial, per in cells[ds].items():
            for est, vals in per.items():
                if est not in run_labels:
                    continue
                r = by_key.get((ds, trial, est))
                if r is None:
                    add("missing", ds, trial, est, detail="trial not in this run")
                    continue
                if r["status"] != "ok":
                    add("failed", ds, trial, est, detail=str(r.get("error") or "job failed")[:200])
                    continue
                for m, base in vals.items():
                    if m not in metrics:
                        continue
                    value = float(r[m]) if cell_status(r, m) == "ok" else np.nan
                    if not np.isfinite(value):
                        add("missing", ds, trial, est, m, base, detail="no value in this run (n/a)")
                        continue
                    n_compared += 1
                    limit = max(tol * abs(base), atol)
                    if value - base > limit:
                        add("regression", ds, trial, est, m, base, value)
                    elif base - value > limit:
                        add("improvement", ds, trial, est, m, base, value)
                for m in metrics:
                    if m not in vals and cell_status(r, m) == "ok":
                        add("new", ds, trial, est, m, value=float(r[m]), detail="metric not in the baseline")
    # cells of the run that the baseline lacks, collapsed per (dataset, estimator)
    extra: dict[tuple[str, str], int] = {}
    for (ds, trial, est), r in by_key.items():
        if ds in cells and (trial in cells[ds] and est in cells[ds][trial]):
            continue
        if est in set(baseline.get("excluded_estimators", [])):
            continue
        if r["status"] == "ok" and str(r.get("family", "")) == "learned":
            continue
        extra[(ds, est)] = extra.get((ds, est), 0) + 1
    for (ds, est), n in sorted(extra.items()):
        add("new", ds, "*", est, detail=f"{n} trial(s) not in the baseline")
    notes += _param_notes(baseline, manifest)
    notes += _fingerprint_notes(baseline, df)
    order = {"regression": 0, "failed": 1, "missing": 2, "improvement": 3, "new": 4}
    frame = pd.DataFrame(found, columns=COLUMNS)
    if len(frame):
        frame = frame.sort_values(["kind", "dataset", "trial", "estimator", "metric"],
                                  key=lambda s: s.map(order) if s.name == "kind" else s, kind="stable")
        frame = frame.reset_index(drop=True)
    return CheckResult(frame, notes, tol, atol, n_compared, strict, not_run)


def _param_notes(baseline: dict, manifest: dict | None) -> list[str]:
    if not manifest:
        return []
    out = []
    for label, info in baseline.get("estimators", {}).items():
        now = manifest.get("estimators", {}).get(label)
        if now is None or "params" not in info:
            continue
        a, b = info["params"], now.get("params", {})
        if a != b:
            gone = "(absent)"
            diff = [f"{k} {a.get(k, gone)!r} -> {b.get(k, gone)!r}" for k in sorted(set(a) | set(b))
                    if k not in a or k not in b or a[k] != b[k]]
            out.append(f"{label}: parameters differ from the baseline's: " + ", ".join(diff))
    return out


def _fingerprint_notes(baseline: dict, df: pd.DataFrame) -> list[str]:
    """Trials whose data fingerprint (files and adapter options, no code) differs from the
    baseline's; fingerprints of another scheme are not compared (one note says so)."""
    out = []
    if "trial_fingerprint" not in df:
        return out
    scheme = baseline.get("fingerprint_scheme", 1)
    if scheme != FINGERPRINT_SCHEME and baseline.get("datasets"):
        return [f"the baseline's trial fingerprints are of scheme {scheme} (this imubench writes "
                f"{FINGERPRINT_SCHEME}: data only): not compared; `--update` records new ones"]
    now = {(r.dataset, r.trial): r.trial_fingerprint
           for r in df[["dataset", "trial", "trial_fingerprint"]].itertuples()}
    for ds, info in baseline.get("datasets", {}).items():
        changed = [t for t, fp in info.get("trials", {}).items()
                   if fp and (ds, t) in now and now[(ds, t)] and now[(ds, t)] != fp]
        if changed:
            out.append(f"{ds}: {len(changed)} trial(s) have different data fingerprints than at baseline time "
                       f"(their files or the adapter's options changed), e.g. {changed[0]}")
    return out


def _num(v: float, fmt: str = "{:.3f}") -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def render_check(result: CheckResult, fmt: str = "terminal", limit: int | None = None) -> str:
    """The findings table, notes and a one-line verdict (``json``: everything as data)."""
    if fmt == "json":
        return json.dumps({"failed": result.failed, "summary": result.summary(), "notes": result.notes,
                           "tolerance": result.tolerance, "abs_tolerance": result.abs_tolerance,
                           "findings": json.loads(result.findings.to_json(orient="records"))}, indent=2,
                          ensure_ascii=False)
    f = result.findings
    shown = f if limit is None else f.head(limit)
    rows = [[r.kind, r.dataset, r.trial, r.estimator, r.metric, _num(r.baseline), _num(r.value),
             _num(r.delta, "{:+.3f}"), _num(r.relative * 100 if np.isfinite(r.relative) else np.nan, "{:+.1f} %"),
             r.detail] for r in shown.itertuples()]
    notes = list(result.notes)
    if limit is not None and len(f) > limit:
        notes.append(f"… {len(f) - limit} more findings (use --format json or --limit 0 for all)")
    if result.count("improvement") and not result.failed:
        notes.append("improvements beyond the tolerance: record them with `imubench check RUN_DIR --baseline FILE "
                     "--update` so that a later regression back to the old values is caught")
    notes.append(result.summary())
    if fmt == "csv":
        return emit_table("", ["kind", "dataset", "trial", "estimator", "metric", "baseline", "value", "delta",
                               "relative", "detail"], rows, "csv")
    if not rows:
        return "\n".join(notes)
    return emit_table("Differences from the baseline (deg; Δ = run − baseline)",
                      ["Kind", "Dataset", "Trial", "Estimator", "Metric", "Baseline", "Run", "Δ", "Δ %", "Detail"],
                      rows, fmt, notes)
