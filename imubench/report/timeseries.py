"""Error over time for one trial of a run saved with ``--save-estimates`` (``imubench plot``).

The estimates come from ``RUN_DIR/estimates/<dataset>/<trial>/<job_id>.npz`` (``t``, ``quat``);
the reference is recomputed by loading the trial again through its dataset adapter, with the
data root recorded in the run's manifest (or the one given).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..core.errors import UsageError
from ..core.metrics import METRICS
from ..runner.rundir import estimate_path, read_bool, read_manifest, read_metrics
from .plots import colour_map, timeseries_plot

__all__ = ["plot_trial", "load_estimates"]


def load_estimates(run_dir: Path, rows: pd.DataFrame) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """{label: (N, 4) quaternions} for the rows that have a saved estimate; {label: reason} else."""
    found, missing = {}, {}
    for _, r in rows.iterrows():
        path = estimate_path(run_dir, r["dataset"], r["trial"], r["job_id"])
        if r["status"] != "ok":
            missing[r["estimator"]] = "failed"
        elif not path.is_file():
            missing[r["estimator"]] = "no saved estimate"
        else:
            with np.load(path, allow_pickle=False) as z:
                found[r["estimator"]] = np.asarray(z["quat"], float)
    return found, missing


def plot_trial(run_dir: str | Path, trial: str, dataset: str | None = None, metric: str = "inclination",
               out: str | Path | None = None, data_root: str | None = None, fmt: str = "png",
               estimators: list[str] | None = None, ymax: float | None = None) -> Path:
    """Write the error-over-time figure of one trial; returns its path
    (default ``RUN_DIR/timeseries_<dataset>_<trial>_<metric>.<fmt>``)."""
    from ..datasets.base import get_dataset
    from ..datasets.config import catalogs_in_use

    if metric not in METRICS:
        raise UsageError(f"unknown metric '{metric}'; valid metrics: {', '.join(METRICS)}")
    run_dir = Path(run_dir)
    df = read_metrics(run_dir)
    rows = df[df["trial"] == trial]
    if dataset:
        rows = rows[rows["dataset"] == dataset]
    if rows.empty:
        names = sorted(set(df["trial"]))
        raise UsageError(f"trial '{trial}' is not in {run_dir} (trials: {', '.join(names[:20])}"
                         f"{' …' if len(names) > 20 else ''})")
    datasets = sorted(set(rows["dataset"]))
    if len(datasets) > 1:
        raise UsageError(f"trial '{trial}' is in several datasets ({', '.join(datasets)}): pass --dataset")
    dataset = datasets[0]
    if estimators:
        unknown = [e for e in estimators if e not in set(rows["estimator"])]
        if unknown:
            raise UsageError(f"estimator(s) {', '.join(unknown)} not in this run; run's: "
                             f"{', '.join(dict.fromkeys(rows['estimator']))}")
        rows = rows[rows["estimator"].isin(estimators)]
    estimates, skipped = load_estimates(run_dir, rows)
    if not estimates:
        raise FileNotFoundError(f"{run_dir}: no saved estimates for {dataset}/{trial}; rerun with "
                                f"`imubench run ... --save-estimates`")
    if METRICS[metric].needs_heading:
        for _, r in rows.iterrows():
            observable = read_bool(r.get("estimates_heading")) and read_bool(r.get("heading_valid", True))
            if r["estimator"] in estimates and not observable:
                estimates.pop(r["estimator"])
                skipped[r["estimator"]] = "cannot observe heading"
        if not estimates:
            raise UsageError(f"no estimator of this run observes heading on {dataset}/{trial}: "
                             f"'{metric}' is n/a (try inclination or total_aligned)")
    manifest = read_manifest(run_dir)
    root = data_root or manifest.get("config", {}).get("data_root")
    with catalogs_in_use(manifest.get("config", {}).get("catalogs", [])):
        tr = get_dataset(dataset, root).load_trial(trial)
    for label, q in list(estimates.items()):
        if q.shape != (tr.n, 4):
            estimates.pop(label)
            skipped[label] = f"estimate has {q.shape[0]} samples, trial has {tr.n} (data changed?)"
    rmse = {r["estimator"]: float(r[metric]) for _, r in rows.iterrows() if r["estimator"] in estimates}
    seen = {r["estimator"] for _, r in rows.iterrows() if read_bool(r.get("seen_in_training"))}
    colours = colour_map(df["estimator"].unique())
    out = Path(out) if out else run_dir / f"timeseries_{dataset}_{trial}_{metric}.{fmt}"
    return timeseries_plot(tr, estimates, metric, out, rmse=rmse, colours=colours,
                           skipped=skipped or None, ymax=ymax, seen=seen)
