"""Error tables shaped like the paper's Tables 4–9: rows = trials (or groups or tags of trials),
columns = estimators, a final Average row; built here from a run's metrics frame and
rendered by :mod:`imubench.report.formats` (terminal, markdown, GitHub markdown, LaTeX, CSV, JSON).

Honesty rules applied to every cell:

- a heading-dependent metric (total, heading) is ``n/a`` for an estimator that cannot observe
  heading (6D filters, yaw-free networks) and for trials whose reference heading is arbitrary;
- a cell whose trial the estimator saw in training is marked with a dagger (†) and explained in
  a footnote; an extra "Average, unseen trials" row then gives the average without them;
- a failed job shows ``failed`` (never a number), and the Average over a column with a failed or
  missing trial is ``n/a``;
- every column states its look-ahead (latency) and how its gains were chosen (header rows in
  LaTeX and the terminal, footnotes everywhere).

Row modes (``by``): ``trial`` (one row per trial), ``group`` (a partition of the trials by their
leading tags; see :func:`trial_groups`) and ``tag`` (one row per tag; a trial appears in every
row of its tags). Group and tag rows are the mean of their trials' RMSE, like the paper's
"Av. …" rows; the Average row is always the mean over the trials, each counted once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..core.errors import UsageError
from ..core.metrics import METRICS
from ..runner.rundir import cell_status, read_bool, tag_list

__all__ = ["ErrorTable", "build_tables", "select_rows", "trial_groups", "format_number", "format_cell",
           "format_mean_ci", "BY", "DAGGER", "DIGITS"]

BY = ("trial", "group", "tag")


def _count(n: int, noun: str) -> str:
    """``"1 trial"``, ``"13 trials"``."""
    return f"{n} {noun}" + ("" if n == 1 else "s")
DAGGER = "†"
DIGITS = 2


# -- selection ----------------------------------------------------------------------------------
def select_rows(df: pd.DataFrame, estimators: list[str] | None = None, trials: str | None = None,
                datasets: list[str] | None = None, strict: bool = True) -> pd.DataFrame:
    """The rows of a run for some estimator labels (globs, e.g. ``madgwick*``), trials (a glob on
    trial names, comma-separated alternatives) and datasets (names); ``None`` keeps all. With
    ``strict``, a selection that matches nothing raises :class:`UsageError` listing what the run
    has (``strict=False``: an empty frame, for one of two compared runs)."""
    from ..datasets.base import select_trials

    for column, wanted, what in (("estimator", estimators, "estimator"), ("dataset", datasets, "dataset")):
        if not wanted:
            continue
        have = list(dict.fromkeys(df[column].astype(str)))
        keep = select_trials(have, ",".join(wanted))
        missing = [w for w in wanted if not select_trials(have, w)]
        if missing and strict:
            raise UsageError(f"no {what} {', '.join(map(repr, missing))} in the run; it has: {', '.join(have)}")
        df = df[df[column].astype(str).isin(keep)]
    if trials:
        have = list(dict.fromkeys(df["trial"].astype(str)))
        keep = select_trials(have, trials)
        if not keep and strict:
            raise UsageError(f"no trial matches {trials!r}; the run has: {', '.join(have)}")
        df = df[df["trial"].astype(str).isin(keep)]
    return df


# -- cells --------------------------------------------------------------------------------------
def _plain(v):
    return v.item() if hasattr(v, "item") else v


def _missing(v) -> bool:
    """What ``Series.dropna`` drops: None, NaN, NaT, ``pd.NA``."""
    return pd.api.types.is_scalar(v) and bool(pd.isna(v))


#: the per-estimator facts an :class:`ErrorTable` keeps from the rows (``column_info``)
_INFO_KEYS = ("estimator_name", "family", "uses_mag", "estimates_heading", "causal", "lookahead_samples", "tuning",
              "params")


def trial_groups(tags: dict[str, list[str]], depth: int | None = None) -> tuple[dict[str, str], int]:
    """A partition of trials into groups by their leading tags; returns ({trial: group}, depth).

    Tags that every trial carries (e.g. BROAD's ``all_trials``) are dropped first. A trial's
    group is its first ``depth`` remaining tags joined by " / ". ``depth=None`` picks the
    shallowest depth that gives at least three groups (BROAD: motion or disturbance type, as in
    its paper; synthetic: static / rotation / translation / combined), else the deepest.
    """
    common = set.intersection(*(set(t) for t in tags.values())) if tags else set()
    rest = {k: [t for t in v if t not in common] for k, v in tags.items()}
    deepest = max((len(v) for v in rest.values()), default=0)

    def at(d):
        return {k: (" / ".join(v[:d]) if v else "untagged") for k, v in rest.items()}

    if depth is None:
        depth = next((d for d in range(1, deepest + 1) if len(set(at(d).values())) >= min(3, len(tags))),
                     max(deepest, 1))
    return at(max(1, depth)), max(1, depth)


@dataclass
class ErrorTable:
    """One dataset's table for one metric.

    ``values``/``status``/``seen`` are rows × estimators (degrees; status ``ok``, ``na``,
    ``failed``, ``missing``); the same per trial are in ``trial_values``/``trial_status``/
    ``trial_seen`` (trials × estimators), with ``members[i]`` the trial indices of row ``i``.
    """

    dataset: str
    metric: str
    rows: list[str]
    columns: list[str]
    values: np.ndarray
    status: np.ndarray
    seen: np.ndarray
    notes: list[str] = field(default_factory=list)
    column_info: dict[str, dict] = field(default_factory=dict)
    by: str = "trial"
    trials: list[str] = field(default_factory=list)
    members: list[list[int]] = field(default_factory=list)
    trial_values: np.ndarray | None = None
    trial_status: np.ndarray | None = None
    trial_seen: np.ndarray | None = None
    trial_tags: dict[str, list[str]] = field(default_factory=dict)
    group_of: dict[str, str] = field(default_factory=dict)
    #: failed physical data checks per trial (``metrics.csv``'s ``data_warnings``), trials without any left out
    trial_warnings: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        if self.trial_values is None:   # a plain per-trial table
            self.trials = self.trials or list(self.rows)
            self.members = self.members or [[i] for i in range(len(self.rows))]
            self.trial_values, self.trial_status, self.trial_seen = self.values, self.status, self.seen

    # -- text ---------------------------------------------------------------------------------
    @property
    def row_header(self) -> str:
        return {"trial": "Trial", "group": "Group", "tag": "Tag"}[self.by]

    @property
    def caption(self) -> str:
        m = METRICS[self.metric]
        what = {"trial": "per-trial", "group": "per-group mean of per-trial",
                "tag": "per-tag mean of per-trial"}[self.by]
        return (f"{self.dataset}: {what} {m.description} (RMSE, {m.unit}); best per row in bold; "
                f"Average = mean over the {_count(len(self.trials), 'trial')}")

    def lookahead_text(self, col: str) -> str:
        """Look-ahead of a column: samples, and seconds when the dataset has one rate."""
        info = self.column_info.get(col, {})
        la = int(info.get("lookahead_samples") or 0)
        causal = read_bool(info.get("causal", True))
        if la == 0:
            return "0 (causal)" if causal else "0"
        fs = info.get("fs_values") or []
        return f"{la} ({la / fs[0]:.2g} s)" if len(fs) == 1 else f"{la} samples"

    def tuning_keys(self) -> dict[str, str]:
        """Footnote letter per distinct gains statement: {statement: letter}."""
        out: dict[str, str] = {}
        for c in self.columns:
            s = self.tuning_text(c)
            if s not in out:
                out[s] = "abcdefghijklmnopqrstuvwxyz"[len(out) % 26]
        return out

    def tuning_text(self, col: str) -> str:
        """How a column's parameters were chosen (user-set parameters are said so)."""
        info = self.column_info.get(col, {})
        base = str(info.get("tuning") or "not stated")
        name = str(info.get("estimator_name") or col)
        if col != name and col.startswith(name + "("):
            return f"set for this run: {col[len(name) + 1:-1]} (class default: {base})"
        return base

    def cell_text(self, i: int, j: int, digits: int = DIGITS) -> str:
        return format_cell(self.status[i, j], self.values[i, j], self.seen[i, j], digits)

    # -- numbers ------------------------------------------------------------------------------
    def averages(self, exclude_seen: bool = False) -> np.ndarray:
        """Column means over all trials; NaN where a trial is n/a, failed or missing.

        ``exclude_seen``: leave out the trials that the column's estimator saw in training.
        """
        ok = self.trial_status == "ok"
        keep = ~self.trial_seen if exclude_seen else np.ones_like(ok)
        usable = ok & keep
        complete = np.all(ok | ~keep, axis=0) & (usable.sum(axis=0) > 0)
        total = np.where(usable, self.trial_values, 0.0).sum(axis=0)
        return np.where(complete, total / np.maximum(usable.sum(axis=0), 1), np.nan)

    def best(self) -> np.ndarray:
        """Per row, the column index of the lowest value (-1 if none)."""
        v = np.where(self.status == "ok", self.values, np.inf)
        if v.shape[1] == 0:
            return np.full(len(v), -1)
        idx = np.argmin(v, axis=1)
        return np.where(np.isfinite(v[np.arange(len(v)), idx]), idx, -1)

    def best_mask(self, values: np.ndarray, ok: np.ndarray, digits: int = DIGITS) -> np.ndarray:
        """Cells equal (as printed) to the row's lowest value: every tie is highlighted."""
        r = np.where(ok, np.round(values, digits), np.inf)
        low = r.min(axis=-1, keepdims=True) if r.shape[-1] else r
        return ok & (r == low) & np.isfinite(low)

    def average_rows(self) -> list[tuple[str, np.ndarray]]:
        """The footer rows: Average, plus "Average, unseen trials" when any cell is daggered."""
        rows = [("Average", self.averages())]
        if self.trial_seen.any():
            rows.append(("Average, unseen trials", self.averages(exclude_seen=True)))
        return rows

    def average_text(self, label: str, avg: np.ndarray) -> list[str]:
        """Footer cells as text; an average over trials seen in training carries the dagger."""
        seen = self.trial_seen.any(axis=0) if label == "Average" else np.zeros(len(avg), bool)
        return [format_number(a) + (DAGGER if s and not math.isnan(a) else "") for a, s in zip(avg, seen, strict=True)]

    def to_frame(self) -> pd.DataFrame:
        """Rows × estimators with text cells (including the average rows)."""
        data = [[self.cell_text(i, j) for j in range(len(self.columns))] for i in range(len(self.rows))]
        labels = list(self.rows)
        for label, avg in self.average_rows():
            data.append(self.average_text(label, avg))
            labels.append(label)
        return pd.DataFrame(data, index=labels, columns=self.columns)


def format_number(a: float, digits: int = DIGITS) -> str:
    """A mean as printed: ``digits`` decimals, ``n/a`` for None or NaN."""
    return "n/a" if a is None or math.isnan(a) else f"{a:.{digits}f}"


def format_cell(status: str, value: float, seen: bool, digits: int = DIGITS) -> str:
    """A cell as printed: the value (degrees, † when seen in training), ``n/a``, ``failed`` or ``–``."""
    if status == "na":
        return "n/a"
    if status == "failed":
        return "failed"
    if status == "missing":
        return "–"
    return f"{value:.{digits}f}" + (DAGGER if seen else "")


def format_mean_ci(mean: float, low: float, high: float, seen: int | bool = False) -> str:
    """A mean over trials with its CI (deg): ``mean [low, high]``, ``mean`` alone when the CI is
    undefined, ``failed`` when no trial has a value; † when the mean includes trials seen in training."""
    if not np.isfinite(mean):
        return "failed"
    ci = f" [{low:.{DIGITS}f}, {high:.{DIGITS}f}]" if np.isfinite(low) and np.isfinite(high) else ""
    return f"{mean:.{DIGITS}f}{ci}" + (DAGGER if seen else "")


# -- building -----------------------------------------------------------------------------------
def build_tables(df: pd.DataFrame, metric: str = "inclination", by: str = "trial", tags: list[str] | None = None,
                 group_depth: int | None = None) -> list[ErrorTable]:
    """One :class:`ErrorTable` per dataset of a run's metrics frame.

    ``by``: ``trial``, ``group`` or ``tag`` (see the module docstring); ``tags``: with
    ``by="tag"``, the tags to show (default: all but those on every trial); ``group_depth``:
    with ``by="group"``, how many leading tags define a group (default: automatic).
    """
    if metric not in METRICS:
        raise UsageError(f"unknown metric '{metric}'; valid metrics: {', '.join(METRICS)}")
    if by not in BY:
        raise UsageError(f"unknown row mode '{by}'; valid: {', '.join(BY)}")
    tf = df["transform"].astype("string").fillna("") if "transform" in df.columns else None
    if tf is not None and tf.ne("").any():
        # a sweep: every transformed copy is its own row (``trial@rate=50``), never merged
        df = df.assign(trial=df["trial"].astype(str) + np.where(tf.ne(""), "@" + tf, ""))
    tables = []
    columns_all = list(dict.fromkeys(df["estimator"]))
    for dataset, sub in df.groupby("dataset", sort=False):
        trials = list(dict.fromkeys(sub["trial"]))
        cols = [c for c in columns_all if c in set(sub["estimator"])]
        n, m = len(trials), len(cols)
        values = np.full((n, m), np.nan)
        status = np.full((n, m), "missing", dtype=object)
        seen = np.zeros((n, m), bool)
        ri = {r: i for i, r in enumerate(trials)}
        ci = {c: j for j, c in enumerate(cols)}
        trial_tags: dict[str, list[str]] = {}
        trial_warnings: dict[str, str] = {}
        keys = [k for k in _INFO_KEYS if k in sub.columns]
        first: dict[str, dict] = {c: {} for c in cols}
        fs_values: dict[str, set] = {c: set() for c in cols}
        for r in sub.to_dict("records"):  # a dict per row (iterrows builds a Series per row: 10x slower)
            i, j = ri[r["trial"]], ci[r["estimator"]]
            status[i, j] = cell_status(r, metric)
            if status[i, j] == "ok":
                values[i, j] = float(r[metric])
            seen[i, j] = read_bool(r.get("seen_in_training", False))
            if r["trial"] not in trial_tags or not trial_tags[r["trial"]]:
                trial_tags[r["trial"]] = tag_list(r.get("trial_tags"))
            warning = r.get("data_warnings")
            if isinstance(warning, str) and warning:
                trial_warnings[r["trial"]] = warning
            # each from the first row that has it: a job that failed before its estimator was
            # built (a trial that did not load, a lost worker) has no tags
            have = first[r["estimator"]]
            for k in keys:
                if k not in have and not _missing(r[k]):
                    have[k] = _plain(r[k])
            if "fs" in r and not _missing(r["fs"]):
                fs_values[r["estimator"]].add(round(float(r["fs"]), 3))
        info = {}
        for c in cols:
            info[c] = {k: first[c][k] for k in keys if k in first[c]}
            if "fs" in sub.columns:
                info[c]["fs_values"] = sorted(fs_values[c])
        labels, members, group_of = _rows(trials, trial_tags, by, tags, group_depth)
        t = ErrorTable(dataset, metric, labels, cols, *_aggregate(values, status, seen, members), column_info=info,
                       by=by, trials=trials, members=members, trial_values=values, trial_status=status,
                       trial_seen=seen, trial_tags=trial_tags, group_of=group_of, trial_warnings=trial_warnings)
        t.notes = _notes(t)
        tables.append(t)
    return tables


def _rows(trials, trial_tags, by, tags, group_depth):
    if by == "trial":
        return list(trials), [[i] for i in range(len(trials))], {}
    if by == "group":
        group_of, _ = trial_groups({t: trial_tags.get(t, []) for t in trials}, group_depth)
        names = list(dict.fromkeys(group_of[t] for t in trials))
        members = [[i for i, t in enumerate(trials) if group_of[t] == g] for g in names]
        return [f"{g} ({len(mm)})" for g, mm in zip(names, members, strict=True)], members, group_of
    common = set.intersection(*(set(trial_tags.get(t, [])) for t in trials)) if trials else set()
    present = list(dict.fromkeys(tag for t in trials for tag in trial_tags.get(t, [])))
    wanted = [t for t in (tags or [x for x in present if x not in common])]
    unknown = [t for t in wanted if t not in present]
    if unknown:
        raise UsageError(f"unknown tag(s) {', '.join(unknown)}; tags of these trials: {', '.join(present) or 'none'}")
    members = [[i for i, t in enumerate(trials) if tag in trial_tags.get(t, [])] for tag in wanted]
    return [f"{g} ({len(mm)})" for g, mm in zip(wanted, members, strict=True)], members, {}


def _aggregate(values, status, seen, members):
    """Row cells from trial cells: the mean of the row's trials (status: any failed -> failed,
    all n/a -> n/a, any missing or n/a among values -> missing)."""
    k, m = len(members), values.shape[1]
    v = np.full((k, m), np.nan)
    s = np.full((k, m), "missing", dtype=object)
    sn = np.zeros((k, m), bool)
    for i, idx in enumerate(members):
        for j in range(m):
            st = status[idx, j]
            sn[i, j] = bool(seen[idx, j].any())
            if (st == "failed").any():
                s[i, j] = "failed"
            elif (st == "na").all():
                s[i, j] = "na"
            elif (st == "ok").all():
                s[i, j], v[i, j] = "ok", float(values[idx, j].mean())
    return v, s, sn


def _notes(t: ErrorTable) -> list[str]:
    notes = []
    if t.by == "group":
        notes.append("Groups: trials grouped by their leading tags; each row is the mean of its trials' RMSE "
                     "(trial count in parentheses).")
    elif t.by == "tag":
        notes.append("Tags: each row is the mean RMSE of the trials with that tag (count in parentheses); "
                     "a trial can count in several rows.")
    if t.trial_seen.any():
        seen_by = [f"{c} ({int(t.trial_seen[:, j].sum())} of {len(t.trials)} trials)"
                   for j, c in enumerate(t.columns) if t.trial_seen[:, j].any()]
        notes.append(f"{DAGGER} the estimator saw this trial in training or validation: not a test result "
                     f"({'; '.join(seen_by)}). 'Average, unseen trials' leaves those trials out.")
    if (t.status == "na").any() and METRICS[t.metric].needs_heading:
        notes.append("n/a: the metric needs heading, which this estimator (6D / yaw-free) or this trial's "
                     "reference cannot provide (or the trial has no reference); use inclination or total_aligned.")
    elif (t.status == "na").any():
        notes.append("n/a: no reference sample to score against (the trial has no reference, or none where "
                     "it is scored).")
    if (t.status == "failed").any():
        notes.append("failed: the job failed (see the `error` column of metrics.csv).")
    if (t.status == "missing").any():
        notes.append("–: not run on this trial.")
    for trial, warning in t.trial_warnings.items():
        notes.append(f"data warning, {trial}: {warning} (`imubench datasets verify`; docs/datasets.md).")
    keys = t.tuning_keys()
    parts = []
    for c in t.columns:
        info = t.column_info.get(c, {})
        sensors = "9D" if read_bool(info.get("uses_mag")) else "6D"
        parts.append(f"{c}: {info.get('family', '?')}, {sensors}, look-ahead {t.lookahead_text(c)}, "
                     f"gains ({keys[t.tuning_text(c)]})")
    notes.append("Estimators — " + "; ".join(parts) + ".")
    notes.append("Gains — " + "; ".join(f"({k}) {s}" for s, k in keys.items()) + ".")
    return notes
