"""Two runs side by side: per dataset, trial and estimator, the change in degrees (B − A).

Cells are matched by (dataset, trial, estimator label). Per estimator, the paired change over
the trials both runs scored is tested with the Wilcoxon signed-rank test (Holm-corrected over
the estimators of a dataset), with the rank-biserial effect size (positive: B is more accurate).
"""
from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats as sps

from ..core.errors import UsageError
from ._text import emit_table
from .stats import holm, rank_biserial
from .tables import build_tables, format_cell

__all__ = ["Comparison", "compare_runs", "render_comparison"]


@dataclass
class Comparison:
    """One dataset's comparison: trials × estimators, values of runs A and B (NaN where no value)."""

    dataset: str
    metric: str
    trials: list[str]
    columns: list[str]
    a: np.ndarray
    b: np.ndarray
    status_a: np.ndarray
    status_b: np.ndarray
    label_a: str = "A"
    label_b: str = "B"
    notes: list[str] = field(default_factory=list)

    @property
    def paired(self) -> np.ndarray:
        return (self.status_a == "ok") & (self.status_b == "ok")

    @property
    def delta(self) -> np.ndarray:
        """B − A, degrees (NaN where not both scored); negative: B is more accurate."""
        return np.where(self.paired, self.b - self.a, np.nan)

    def per_estimator(self) -> pd.DataFrame:
        """Per estimator: n paired, mean A, mean B, mean and median Δ (deg), trials worse/better
        in B, Wilcoxon p, Holm p, effect (rank-biserial of B − A; positive: B lower)."""
        recs = []
        for j, c in enumerate(self.columns):
            ok = self.paired[:, j]
            d = self.b[ok, j] - self.a[ok, j]
            rec = {"estimator": c, "n": int(ok.sum()),
                   "mean_a": float(self.a[ok, j].mean()) if ok.any() else np.nan,
                   "mean_b": float(self.b[ok, j].mean()) if ok.any() else np.nan,
                   "mean_delta": float(d.mean()) if d.size else np.nan,
                   "median_delta": float(np.median(d)) if d.size else np.nan,
                   "worse": int((d > 0).sum()), "better": int((d < 0).sum()), "p": np.nan,
                   "effect": rank_biserial(d) if d.size else np.nan}
            if d.size and np.any(d != 0):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    rec["p"] = float(sps.wilcoxon(d).pvalue)
            elif d.size:
                rec["p"] = 1.0
            recs.append(rec)
        out = pd.DataFrame(recs)
        if len(out):
            out["p_holm"] = holm(out["p"].to_numpy())
        return out


def _frame_tables(df: pd.DataFrame, metric: str):
    return {t.dataset: t for t in build_tables(df, metric)} if len(df) else {}


def _by_name(df: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, str]]:
    if "estimator_name" not in df or df.groupby("estimator_name")["estimator"].nunique().max() > 1:
        raise UsageError("match='name' needs one setting per estimator name in each run")
    labels = dict(zip(df["estimator_name"], df["estimator"], strict=True))
    return df.assign(estimator=df["estimator_name"]), labels


def compare_runs(df_a: pd.DataFrame, df_b: pd.DataFrame, metric: str = "inclination", label_a: str = "A",
                 label_b: str = "B", match: str = "label") -> list[Comparison]:
    """One :class:`Comparison` per dataset in either run (cells absent from a run are "missing").

    ``match``: pair estimators by their ``label`` (name and non-default parameters) or by their
    registered ``name`` (e.g. default against tuned gains: ``madgwick`` vs ``madgwick(beta=0.05)``).
    """
    if match not in ("label", "name"):
        raise UsageError(f"match must be 'label' or 'name', got {match!r}")
    settings = []
    if match == "name":
        (df_a, la), (df_b, lb) = _by_name(df_a), _by_name(df_b)
        settings = [f"{n}: {la[n]} → {lb[n]}" for n in la if n in lb and la[n] != lb[n]]
    ta, tb = _frame_tables(df_a, metric), _frame_tables(df_b, metric)
    out = []
    for ds in list(dict.fromkeys([*ta, *tb])):
        A, B = ta.get(ds), tb.get(ds)
        trials = list(dict.fromkeys((A.trials if A else []) + (B.trials if B else [])))
        cols = list(dict.fromkeys((A.columns if A else []) + (B.columns if B else [])))
        n, m = len(trials), len(cols)
        va, vb = np.full((n, m), np.nan), np.full((n, m), np.nan)
        sa, sb = np.full((n, m), "missing", dtype=object), np.full((n, m), "missing", dtype=object)
        for T, v, s in ((A, va, sa), (B, vb, sb)):
            if T is None:
                continue
            for i, tr in enumerate(T.trials):
                for j, c in enumerate(T.columns):
                    ii, jj = trials.index(tr), cols.index(c)
                    v[ii, jj], s[ii, jj] = T.trial_values[i, j], T.trial_status[i, j]
        cmp = Comparison(ds, metric, trials, cols, va, vb, sa, sb, label_a, label_b)
        only_a = [c for c in cols if B is None or c not in B.columns]
        only_b = [c for c in cols if A is None or c not in A.columns]
        if only_a:
            cmp.notes.append(f"only in {label_a}: {', '.join(only_a)}")
        if only_b:
            cmp.notes.append(f"only in {label_b}: {', '.join(only_b)}")
        if settings:
            cmp.notes.append("matched by estimator name: " + "; ".join(settings))
        out.append(cmp)
    return out


def _cell(c: Comparison, i: int, j: int) -> str:
    if c.paired[i, j]:
        return f"{c.a[i, j]:.2f} → {c.b[i, j]:.2f} ({c.b[i, j] - c.a[i, j]:+.2f})"
    return f"{format_cell(c.status_a[i, j], c.a[i, j], False)} → {format_cell(c.status_b[i, j], c.b[i, j], False)}"


def _p(v: float) -> str:
    return "–" if not np.isfinite(v) else ("<0.001" if v < 0.001 else f"{v:.3f}")


def render_comparison(comps: list[Comparison], fmt: str = "terminal") -> str:
    """The diff tables (trials × estimators, "A → B (Δ)") and the per-estimator summaries."""
    if fmt == "json":
        return json.dumps([{"dataset": c.dataset, "metric": c.metric, "a": c.label_a, "b": c.label_b,
                            "notes": c.notes,
                            "cells": [{"trial": t, "estimator": e,
                                       "a": None if c.status_a[i, j] != "ok" else float(c.a[i, j]),
                                       "b": None if c.status_b[i, j] != "ok" else float(c.b[i, j]),
                                       "status_a": str(c.status_a[i, j]), "status_b": str(c.status_b[i, j]),
                                       "delta": None if math.isnan(c.delta[i, j]) else float(c.delta[i, j])}
                                      for i, t in enumerate(c.trials) for j, e in enumerate(c.columns)],
                            "summary": json.loads(c.per_estimator().to_json(orient="records"))}
                           for c in comps], indent=2, ensure_ascii=False)
    parts = []
    for c in comps:
        if fmt == "csv":
            rows = [[c.dataset, t, e, str(c.status_a[i, j]), str(c.status_b[i, j]),
                     "" if c.status_a[i, j] != "ok" else f"{c.a[i, j]:.6g}",
                     "" if c.status_b[i, j] != "ok" else f"{c.b[i, j]:.6g}",
                     "" if math.isnan(c.delta[i, j]) else f"{c.delta[i, j]:.6g}"]
                    for i, t in enumerate(c.trials) for j, e in enumerate(c.columns)]
            parts.append(emit_table("", ["dataset", "trial", "estimator", "status_a", "status_b", "a", "b", "delta"],
                                    rows, "csv"))
            continue
        rows = [[t] + [_cell(c, i, j) for j in range(len(c.columns))] for i, t in enumerate(c.trials)]
        s = c.per_estimator()
        rows.append(["Average (paired trials)"] + [
            "–" if not r.n else f"{r.mean_a:.2f} → {r.mean_b:.2f} ({r.mean_delta:+.2f})" for r in s.itertuples()])
        title = (f"{c.dataset}: {c.metric} error (RMSE, deg), {c.label_a} → {c.label_b} (Δ = B − A; negative: "
                 f"B more accurate)")
        parts.append(emit_table(title, ["Trial"] + c.columns, rows, fmt, c.notes))
        srows = [[r.estimator, str(r.n), f"{r.mean_delta:+.3f}" if r.n else "–",
                  f"{r.median_delta:+.3f}" if r.n else "–", f"{r.worse}/{r.n}", f"{r.better}/{r.n}", _p(r.p),
                  _p(r.p_holm), "–" if not np.isfinite(r.effect) else f"{-r.effect + 0.0:+.2f}"]
                 for r in s.itertuples()]
        parts.append(emit_table(f"{c.dataset}: change per estimator", [
            "Estimator", "n", "mean Δ", "median Δ", "worse", "better", "p (Wilcoxon)", "p (Holm)", "effect r"],
            srows, fmt, ["effect r: rank-biserial correlation of the paired changes (−1: B lower on every trial, "
                         "+1: B higher on every trial)."]))
    return "\n\n".join(parts)
