"""Generalisation sweeps: re-run a benchmark over transformed copies of each trial and report the
error against the varied quantity (mean and 95 % bootstrap CI over trials, the report's
:func:`~imubench.report.stats.bootstrap_ci`)."""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.atomic import atomic_write_text
from ..core.errors import UsageError
from ..core.metrics import METRICS
from ..runner.api import run
from ..runner.rundir import SWEEP_CSV, SWEEP_JSON, read_manifest
from ..transforms import parse_transform

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["parse_vary", "sweep", "summarise", "SweepResult", "plot_sweep"]

_NUM = re.compile(r"^\s*([-+0-9.eE]+)\s*(.*?)\s*$")


def parse_vary(text: str) -> tuple[str, list[str]]:
    """``"gyro_bias=0,0.5,1deg/s"`` -> ``("gyro_bias", ["gyro_bias=0deg/s", "gyro_bias=0.5deg/s", …])``.

    A unit written after the last value applies to every value without one.
    """
    name, eq, values = text.partition("=")
    name = name.strip()
    if not eq or not values.strip():
        raise UsageError(f"--vary expects NAME=V1,V2,…[UNIT], got {text!r}")
    parts = [v.strip() for v in values.split(",") if v.strip()]
    matches = [_NUM.match(p) for p in parts]
    if not all(matches):
        raise UsageError(f"--vary {text!r}: values must be numbers (with an optional unit)")
    unit = matches[-1].group(2)
    specs = [f"{name}={m.group(1)}{m.group(2) or unit}" for m in matches]
    for s in specs:
        parse_transform(s)
    return name, specs


def summarise(df: pd.DataFrame, metric: str, specs: list[str]) -> pd.DataFrame:
    """Rows = (varied value, estimator): mean, 95 % CI (:func:`~imubench.report.stats.bootstrap_ci`;
    NaN for fewer than two trials), n trials, failed jobs, and how many of the trials the estimator
    saw in training (a transformed copy of a training trial is still seen)."""
    import pandas as pd  # here, like scipy.stats (bootstrap_ci): the sweep plans without them

    from ..report.stats import bootstrap_ci

    rows = []
    for spec in specs:
        value = parse_transform(spec)[1]
        sub = df[df["transform"].fillna("").str.split(";").str[0] == spec]
        for est, g in sub.groupby("estimator", sort=False):
            ok = g[g["status"] == "ok"][metric].to_numpy(dtype=float)
            lo, hi = bootstrap_ci(ok)
            seen = int(g["seen_in_training"].astype(bool).sum()) if "seen_in_training" in g else 0
            rows.append({"vary": spec, "value": value, "estimator": est,
                         "mean": float(np.mean(ok)) if len(ok) else np.nan,
                         "ci_low": lo, "ci_high": hi, "n": int(len(ok)), "failed": int((g["status"] != "ok").sum()),
                         "seen_in_training": seen})
    return pd.DataFrame(rows)


@dataclass
class SweepResult:
    """The jobs (one row per estimator × trial × value) and the summary per value and estimator."""

    name: str
    metric: str
    specs: list[str]
    jobs: pd.DataFrame
    summary: pd.DataFrame
    run_dir: Path

    def table(self) -> pd.DataFrame:
        """Rows = varied value, columns = estimators, cells ``mean [low, high]`` (``mean`` alone where
        the CI is undefined); † when the mean includes trials the estimator saw in training."""
        from ..report.tables import format_mean_ci

        s = self.summary.copy()
        s["cell"] = [format_mean_ci(m, lo, hi, seen)
                     for m, lo, hi, seen in zip(s["mean"], s["ci_low"], s["ci_high"], s["seen_in_training"],
                                                strict=True)]
        t = s.pivot(index="vary", columns="estimator", values="cell")
        return t.loc[self.specs, list(dict.fromkeys(s["estimator"]))]


def plot_sweep(result: SweepResult, path: Path) -> Path:
    """Mean error against the varied value with 95 % CI bands, one line per estimator."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from ..report.plots import estimator_colour

    fig, ax = plt.subplots(figsize=(6.5, 4.0), dpi=120)
    for est, g in result.summary.groupby("estimator", sort=False):
        g = g.sort_values("value")
        c = estimator_colour(est)
        ax.plot(g["value"], g["mean"], "o-", color=c, label=est)
        ax.fill_between(g["value"], g["ci_low"], g["ci_high"], color=c, alpha=0.2)
    ax.set_xlabel(result.name + (" (Hz)" if result.name == "rate" else " (SI units)"))
    ax.set_ylabel(f"{result.metric} error RMSE (deg), mean over trials")
    ax.set_title(f"sweep over {result.name}: mean and 95 % bootstrap CI")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def sweep(estimators: list[str] | str, datasets: list[str] | str, vary: str, metric: str = "inclination",
          base: list[str] | None = None, out: str | Path | None = None, **run_kwargs: Any) -> SweepResult:
    """Run ``estimators`` on every trial once per value of ``vary`` (``"rate=50,100,200"``).

    ``base``: transforms applied after the varied one in every run (e.g. ``["gyro_noise=0.01"]``).
    Writes ``sweep.csv`` (summary), ``sweep.json`` and ``sweep_<metric>.png`` into the run directory.
    """
    if metric not in METRICS:
        raise UsageError(f"unknown metric '{metric}'; valid metrics: {', '.join(METRICS)}")
    name, specs = parse_vary(vary)
    base = list(base or [])
    for b in base:
        parse_transform(b)
    chains = [[s, *base] for s in specs]
    resume = run_kwargs.get("resume")
    if resume is not None:
        recorded = (read_manifest(resume).get("config") or {}).get("transforms")
        if recorded != chains:
            raise UsageError(f"{resume} is not this sweep's run: it varied {recorded}, this sweep varies {chains} "
                             "(give --vary and --with as in the first run)")
    df = run(estimators, datasets, transforms=chains, out=out, **run_kwargs)
    run_dir = Path(df.attrs["run_dir"])
    result = SweepResult(name, metric, specs, df, summarise(df, metric, specs), run_dir)
    atomic_write_text(run_dir / SWEEP_CSV, result.summary.to_csv(index=False))
    atomic_write_text(run_dir / SWEEP_JSON, json.dumps({
        "vary": name, "values": specs, "base": base, "metric": metric,
        "summary": result.summary.to_dict(orient="records")}, indent=2, default=float))
    plot_sweep(result, run_dir / f"sweep_{metric}.png")
    return result
