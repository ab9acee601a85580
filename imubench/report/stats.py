"""Statistics over per-trial errors (scipy only; nothing hand-rolled but Holm's step-down rule).

- :func:`summary`: per estimator over the trials of a table: n, mean, median, std (ddof 1) and a
  95 % bootstrap confidence interval of the mean (``scipy.stats.bootstrap``, BCa, seeded; the
  percentile interval where BCa is undefined, e.g. for tiny samples).
- :func:`paired_tests`: every pair of estimators over the trials both have a value for:
  Wilcoxon signed-rank test (``scipy.stats.wilcoxon``, two-sided), Holm-corrected over all
  pairs of the table, with the matched-pairs rank-biserial correlation as effect size and the
  median paired difference in degrees.
"""
from __future__ import annotations

import itertools
import warnings

import numpy as np
import pandas as pd

from ..core.errors import UsageError
from .tables import ErrorTable

__all__ = ["summary", "paired_tests", "holm", "rank_biserial", "bootstrap_ci", "render_stats", "SEED"]

SEED = 20230213
CONFIDENCE = 0.95


def _sps():
    """``scipy.stats``, imported on first use (~1 s: a sweep's or run's parent plans without it)."""
    from scipy import stats

    return stats


def bootstrap_ci(x: np.ndarray, confidence: float = CONFIDENCE, n_resamples: int = 9999,
                 seed: int = SEED) -> tuple[float, float]:
    """Bootstrap CI of the mean of ``x`` (BCa, percentile fallback); (nan, nan) for n < 2."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return float("nan"), float("nan")
    if np.ptp(x) == 0:
        return float(x[0]), float(x[0])
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = _sps().bootstrap((x,), np.mean, confidence_level=confidence, n_resamples=n_resamples,
                                method=method, rng=np.random.default_rng(seed), vectorized=True)
        lo, hi = res.confidence_interval
        if np.isfinite(lo) and np.isfinite(hi):
            return float(lo), float(hi)
    return float("nan"), float("nan")


def summary(table: ErrorTable, exclude_seen: bool = False, seed: int = SEED) -> pd.DataFrame:
    """Per estimator (index) over the table's trials: n, mean, median, std, ci_low, ci_high (deg).

    Trials where the estimator has no value (n/a, failed, missing) are left out and counted in
    ``n_excluded``; ``exclude_seen`` also leaves out trials the estimator saw in training.
    """
    rows = {}
    for j, c in enumerate(table.columns):
        ok = table.trial_status[:, j] == "ok"
        if exclude_seen:
            ok &= ~table.trial_seen[:, j]
        x = table.trial_values[ok, j]
        lo, hi = bootstrap_ci(x, seed=seed)
        rows[c] = {"n": int(x.size), "n_excluded": int(len(table.trials) - x.size),
                   "mean": float(np.mean(x)) if x.size else np.nan,
                   "median": float(np.median(x)) if x.size else np.nan,
                   "std": float(np.std(x, ddof=1)) if x.size > 1 else np.nan,
                   "ci_low": lo, "ci_high": hi,
                   "seen_in_training": int(table.trial_seen[ok, j].sum())}
    return pd.DataFrame.from_dict(rows, orient="index")


def holm(p: np.ndarray) -> np.ndarray:
    """Holm's step-down adjusted p-values (family-wise error control), NaN kept as NaN."""
    p = np.asarray(p, float)
    out = np.full_like(p, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = ok.size
    if m == 0:
        return out
    order = ok[np.argsort(p[ok], kind="stable")]
    adj = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out[order] = adj
    return out


def rank_biserial(d: np.ndarray) -> float:
    """Matched-pairs rank-biserial correlation of differences ``d = a - b`` (zeros dropped):
    ``(R₋ - R₊) / (R₋ + R₊)`` with R the rank sums of |d|; +1: ``a`` lower on every trial."""
    d = np.asarray(d, float)
    d = d[d != 0]
    if d.size == 0:
        return 0.0
    r = _sps().rankdata(np.abs(d))
    neg, pos = r[d < 0].sum(), r[d > 0].sum()
    return float((neg - pos) / (neg + pos))


def paired_tests(table: ErrorTable, exclude_seen: bool = False) -> pd.DataFrame:
    """Wilcoxon signed-rank test for every pair of estimators (a, b) over the trials both have.

    Columns: a, b, n (pairs), seen (pairs where a or b saw the trial in training), median_diff
    (deg, a − b), wins_a (trials where a is lower),
    statistic, p, p_holm, effect (rank-biserial, positive: a is more accurate), better
    (the estimator with the lower median error where p_holm < 0.05, else "").
    """
    recs = []
    ok = table.trial_status == "ok"
    if exclude_seen:
        ok = ok & ~table.trial_seen
    for ja, jb in itertools.combinations(range(len(table.columns)), 2):
        both = ok[:, ja] & ok[:, jb]
        d = table.trial_values[both, ja] - table.trial_values[both, jb]
        seen = table.trial_seen[both, ja] | table.trial_seen[both, jb]
        rec = {"a": table.columns[ja], "b": table.columns[jb], "n": int(both.sum()), "seen": int(seen.sum()),
               "median_diff": float(np.median(d)) if d.size else np.nan, "wins_a": int((d < 0).sum()),
               "statistic": np.nan, "p": np.nan, "effect": rank_biserial(d) if d.size else np.nan}
        if d.size >= 1 and np.any(d != 0):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = _sps().wilcoxon(d, zero_method="wilcox", alternative="two-sided")
            rec["statistic"], rec["p"] = float(res.statistic), float(res.pvalue)
        elif d.size >= 1:
            rec["statistic"], rec["p"] = 0.0, 1.0
        recs.append(rec)
    out = pd.DataFrame(recs, columns=["a", "b", "n", "seen", "median_diff", "wins_a", "statistic", "p", "effect"])
    out["p_holm"] = holm(out["p"].to_numpy()) if len(out) else []
    out["better"] = [("" if not (np.isfinite(p) and p < 0.05) else (r.a if r.effect > 0 else r.b))
                     for r, p in zip(out.itertuples(), out["p_holm"], strict=True)]
    return out[["a", "b", "n", "seen", "median_diff", "wins_a", "statistic", "p", "p_holm", "effect", "better"]]


def _fmt(v, digits=2):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def _p(v):
    if not np.isfinite(v):
        return "–"
    return "<0.001" if v < 0.001 else f"{v:.3f}"


def summary_rows(s: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """Header and text rows of a :func:`summary` frame."""
    head = ["Estimator", "n", "mean", "median", "std", "95 % CI of the mean"]
    rows = [[c, str(int(r["n"])) + (f" ({int(r['seen_in_training'])}†)" if r["seen_in_training"] else "")
             + (f" (+{int(r['n_excluded'])} n/a)" if r["n_excluded"] else ""), _fmt(r["mean"]),
             _fmt(r["median"]), _fmt(r["std"]),
             "–" if not np.isfinite(r["ci_low"]) else f"[{r['ci_low']:.2f}, {r['ci_high']:.2f}]"]
            for c, r in s.iterrows()]
    return head, rows


def paired_rows(p: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """Header and text rows of a :func:`paired_tests` frame."""
    head = ["A", "B", "n", "median A−B (deg)", "A lower", "W", "p", "p (Holm)", "effect r", "better"]
    rows = [[r.a, r.b, str(r.n) + (f" ({r.seen}†)" if r.seen else ""), _fmt(r.median_diff), f"{r.wins_a}/{r.n}",
             _fmt(r.statistic, 1), _p(r.p),
             _p(r.p_holm), _fmt(r.effect), r.better or "–"] for r in p.itertuples()]
    return head, rows


STATS_NOTE = ("Bootstrap: 9999 resamples of the trials, BCa, seed {seed}. Paired: Wilcoxon signed-rank over the "
              "trials both estimators have, two-sided, Holm-corrected over the {m} pairs of this table; effect r = "
              "matched-pairs rank-biserial correlation (+1: A lower on every trial); 'better' where p (Holm) < 0.05; "
              "n (k†): k of the trials were seen in training (use --exclude-seen to leave them out).")


def render_stats(table: ErrorTable, fmt: str = "markdown", exclude_seen: bool = False) -> str:
    """The summary and the paired comparisons of one table as text (terminal, markdown, github,
    latex, csv or json)."""
    from tabulate import tabulate

    from .formats import latex_escape

    s, p = summary(table, exclude_seen), paired_tests(table, exclude_seen)
    title = f"{table.dataset}: {table.metric} error per trial (deg), statistics over {len(table.trials)} trials"
    note = STATS_NOTE.format(seed=SEED, m=len(p))
    if fmt == "json":
        import json
        return json.dumps({"dataset": table.dataset, "metric": table.metric,
                           "summary": json.loads(s.to_json(orient="index")),
                           "paired": json.loads(p.to_json(orient="records")), "note": note}, indent=2,
                          ensure_ascii=False)
    if fmt == "csv":
        s2 = s.rename_axis("estimator").reset_index()
        s2.insert(0, "dataset", table.dataset)
        p2 = p.copy()
        p2.insert(0, "dataset", table.dataset)
        return s2.to_csv(index=False) + "\n" + p2.to_csv(index=False)
    sh, sr = summary_rows(s)
    ph, pr = paired_rows(p)
    if fmt == "latex":
        def tab(head, rows, spec):
            lines = [f"\\begin{{tabular}}{{{spec}}}", r"\toprule",
                     " & ".join(f"\\textbf{{{latex_escape(h)}}}" for h in head) + r" \\", r"\midrule"]
            lines += [" & ".join(latex_escape(c) for c in row) + r" \\" for row in rows]
            return lines + [r"\bottomrule", r"\end{tabular}"]
        lines = [r"\begin{table*}[!ht]", f"\\caption{{{latex_escape(title)}.}}", r"\centering"]
        lines += tab(sh, sr, "l" + "c" * (len(sh) - 1)) + [r"\par\medskip"] + tab(ph, pr, "ll" + "c" * (len(ph) - 2))
        lines += [r"\par\smallskip", f"\\parbox{{\\textwidth}}{{\\footnotesize {latex_escape(note)}}}",
                  r"\end{table*}"]
        return "\n".join(lines)
    tf = {"markdown": "pipe", "github": "github", "terminal": "simple_outline"}.get(fmt)
    if tf is None:
        raise UsageError(f"unknown format '{fmt}' for statistics")
    bold = "**{}**" if fmt != "terminal" else "{}"
    return (f"{bold.format(title)}\n\n" + tabulate(sr, headers=sh, tablefmt=tf, disable_numparse=True)
            + "\n\n" + tabulate(pr, headers=ph, tablefmt=tf, disable_numparse=True) + f"\n\n{note}")
