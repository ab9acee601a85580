"""Figures: boxplots of per-trial errors like the paper's Figures 14–18 and error-over-time plots
of one trial (matplotlib, Agg backend; PNG, SVG or PDF by the file's extension).

Boxes: median, quartiles, whiskers at 1.5 IQR, outliers as points; one box per estimator,
optionally split by trial group (BROAD's motion groups). Every estimator keeps its colour in
every figure: a stable hash of its label picks a palette slot; within one figure (or one
report, via :func:`colour_map`) clashes move to the next free slot in a fixed order.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
from importlib.metadata import version
from pathlib import Path

import numpy as np

from ..core.atomic import atomic_write_bytes
from ..core.errors import UsageError
from ..core.metrics import METRICS
from .tables import DAGGER, ErrorTable

__all__ = ["estimator_colour", "colour_map", "boxplot", "boxplot_figure", "boxplot_key", "write_boxplots",
           "error_series", "timeseries_plot", "timeseries_figure", "FIGURE_FORMATS"]

FIGURE_FORMATS = ("png", "svg", "pdf")
#: matplotlib's "tab20" colours (a test compares them), so picking colours needs no matplotlib
_TAB20_HEX = ("1f77b4", "aec7e8", "ff7f0e", "ffbb78", "2ca02c", "98df8a", "d62728", "ff9896", "9467bd", "c5b0d5",
              "8c564b", "c49c94", "e377c2", "f7b6d2", "7f7f7f", "c7c7c7", "bcbd22", "dbdb8d", "17becf", "9edae5")
_TAB20 = tuple(tuple(int(h[i:i + 2], 16) / 255 for i in (0, 2, 4)) for h in _TAB20_HEX)
_PALETTE = tuple(_TAB20[0::2]) + tuple(_TAB20[1::2])   # the ten strong colours first, then their light twins


#: the code a boxplot is drawn by (part of its key): this module and the tables it draws from
PLOTS_SOURCE = Path(__file__).resolve()
TABLES_SOURCE = PLOTS_SOURCE.with_name("tables.py")


@functools.cache
def _drawing_code_digest() -> bytes:
    """SHA-256 of the drawing code's files, read once per process (not once per boxplot)."""
    return hashlib.sha256(PLOTS_SOURCE.read_bytes() + b"\0" + TABLES_SOURCE.read_bytes()).digest()

def _pyplot():
    """matplotlib's pyplot on the Agg backend, imported on the first figure (0.3 s)."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    return plt


def _slot(label: str) -> int:
    return int(hashlib.md5(label.encode()).hexdigest(), 16) % len(_PALETTE)


def estimator_colour(label: str) -> tuple[float, float, float]:
    """The colour an estimator label gets when nothing clashes with it (its hashed slot)."""
    return _PALETTE[_slot(label)]


def colour_map(labels) -> dict[str, tuple[float, float, float]]:
    """Colours for a set of labels: each its hashed slot, clashes resolved in sorted label
    order by taking the next free slot (the same set always gives the same colours)."""
    used: set[int] = set()
    out = {}
    for label in sorted(set(labels)):
        s = _slot(label)
        for k in range(len(_PALETTE)):
            if (s + k) % len(_PALETTE) not in used or len(used) >= len(_PALETTE):
                s = (s + k) % len(_PALETTE)
                break
        used.add(s)
        out[label] = _PALETTE[s]
    return out


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    if path.suffix.lower().lstrip(".") not in FIGURE_FORMATS:
        raise UsageError(f"{path}: figure format must be one of {', '.join(FIGURE_FORMATS)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    plt = _pyplot()
    with plt.rc_context({"svg.fonttype": "none"}):   # SVG text stays text (searchable)
        fig.savefig(path)
    plt.close(fig)
    return path


def _box_data(table: ErrorTable, rows: np.ndarray | None = None):
    """Per column: the per-trial values that have a number (restricted to trial indices ``rows``)."""
    cols, data, seen = [], [], []
    for j, c in enumerate(table.columns):
        ok = table.trial_status[:, j] == "ok"
        if rows is not None:
            mask = np.zeros_like(ok)
            mask[rows] = True
            ok &= mask
        cols.append(c)
        data.append(table.trial_values[ok, j])
        seen.append(bool(table.trial_seen[ok, j].any()))
    return cols, data, seen


def boxplot(table: ErrorTable, path: str | Path, by_group: bool = False,
            colours: dict[str, tuple] | None = None) -> Path:
    """Write one boxplot of a table's per-trial values (one box per estimator; ``by_group``:
    one cluster of boxes per trial group, from the table's ``group_of`` or computed here)."""
    fig, _ = boxplot_figure(table, by_group, colours)
    return _save(fig, path)


def boxplot_figure(table: ErrorTable, by_group: bool = False, colours: dict[str, tuple] | None = None):
    """The boxplot figure and its boxes: ``[{"estimator", "group", "values", "parts"}]`` where
    ``parts`` holds the matplotlib artists of that box (median, whiskers, fliers, box)."""
    cols_all, data_all, seen_all = _box_data(table)
    keep = [j for j, d in enumerate(data_all) if d.size]
    cols = [cols_all[j] for j in keep]
    colours = colours or colour_map(table.columns)
    na = [c for c, d in zip(cols_all, data_all, strict=True) if not d.size]
    metric = METRICS[table.metric]
    if by_group:
        from .tables import trial_groups
        group_of = table.group_of or trial_groups({t: table.trial_tags.get(t, []) for t in table.trials})[0]
        groups = list(dict.fromkeys(group_of[t] for t in table.trials))
    else:
        groups = [None]
    width = max(4.5, 0.55 * len(cols) * len(groups) + 1.8) if by_group else max(4.5, 1.0 * len(cols) + 1.8)
    fig, ax = _pyplot().subplots(figsize=(min(width, 12.0), 4.4), dpi=100)
    boxes = []
    if cols:
        step = len(cols) + 1
        ticks, ticklabels = [], []
        for g_i, g in enumerate(groups):
            rows = None if g is None else np.array([i for i, t in enumerate(table.trials) if group_of[t] == g])
            _, data, seen = _box_data(table, rows)
            pos = [g_i * step + k + 1 for k in range(len(cols))]
            vals = [data[j] if data[j].size else np.array([np.nan]) for j in keep]
            parts = ax.boxplot(vals, positions=pos, widths=0.7, whis=1.5, patch_artist=True, showfliers=True,
                               manage_ticks=False, flierprops={"marker": "o", "markersize": 3.5, "alpha": 0.7},
                               medianprops={"color": "black", "linewidth": 1.4})
            for k, (patch, c) in enumerate(zip(parts["boxes"], cols, strict=True)):
                patch.set_facecolor(colours[c])
                patch.set_alpha(0.85)
                boxes.append({"estimator": c, "group": g, "values": data[keep[k]],
                              "parts": {key: parts[key][k] for key in ("boxes", "medians", "fliers")} | {
                                  "whiskers": parts["whiskers"][2 * k:2 * k + 2]}})
            if g is None:
                ticks += pos
                ticklabels += [c + (DAGGER if seen_all[cols_all.index(c)] else "") for c in cols]
            else:
                ticks.append(float(np.mean(pos)))
                n = 0 if rows is None else len(rows)
                ticklabels.append(f"{g} ({n})")
                if g_i:
                    ax.axvline(g_i * step, color="0.85", linewidth=0.8, zorder=0)
        ax.set_xticks(ticks)
        ax.set_xticklabels(ticklabels, rotation=30, ha="right")
        if by_group:
            from matplotlib.patches import Patch
            ax.legend(handles=[Patch(facecolor=colours[c], label=c + (DAGGER if seen_all[cols_all.index(c)] else ""))
                               for c in cols], fontsize=7, ncol=min(4, len(cols)), loc="upper left", frameon=False)
    else:
        ax.text(0.5, 0.5, f"no values for {table.metric}", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel(f"{table.metric} error, RMSE per trial (deg)")
    split = " by group" if by_group else ""
    ax.set_title(f"{table.dataset}: {metric.description}{split} (n = {len(table.trials)} trials)", fontsize=9)
    foot = []
    if na:
        foot.append(f"not shown (n/a or failed): {', '.join(na)}")
    if any(seen_all):
        foot.append(f"{DAGGER} includes trials seen in training")
    if foot:
        fig.text(0.01, 0.01, "; ".join(foot), fontsize=7, color="0.35")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout(rect=(0, 0.03 if foot else 0, 1, 1))
    return fig, boxes


def _matplotlibrc() -> list[str]:
    """The bytes (hex) of the matplotlibrc files matplotlib would read ("" where absent)."""
    env = os.environ.get("MATPLOTLIBRC", "")
    config = os.environ.get("MPLCONFIGDIR") or os.path.join(os.path.expanduser("~"), ".config", "matplotlib")
    out = []
    for name in ("matplotlibrc", env, os.path.join(env, "matplotlibrc"), os.path.join(config, "matplotlibrc")):
        try:
            out.append(Path(name).read_bytes().hex() if name and Path(name).is_file() else "")
        except OSError:
            out.append("")
    return out


def boxplot_key(table: ErrorTable, by_group: bool, colours: dict[str, tuple], fmt: str) -> str:
    """Content hash (sha256 hex) of everything :func:`boxplot` draws from: the table's per-trial
    values, statuses, training marks and labels, the grouping, the colours, the format, this
    module's and ``tables.py``'s source, matplotlib's version and the matplotlibrc files it
    reads (``./matplotlibrc``, ``$MATPLOTLIBRC``, the user's)."""
    h = hashlib.sha256()
    rc = _matplotlibrc()
    h.update(json.dumps([
        2, version("matplotlib"), rc, fmt, by_group, table.dataset, table.metric, METRICS[table.metric].description,
        table.trials, table.columns, [list(colours[c]) for c in table.columns],
        table.trial_status.tolist(), table.trial_seen.tolist(),
        (table.group_of, table.trial_tags) if by_group else None], default=str).encode())
    h.update(np.ascontiguousarray(table.trial_values, dtype=float).tobytes())
    h.update(_drawing_code_digest())
    return h.hexdigest()


def write_boxplots(tables: list[ErrorTable], out_dir: str | Path, fmt: str = "png", by_group: bool = False,
                   colours: dict | None = None, store: str | Path | None = None) -> list[Path]:
    """One boxplot per dataset: ``out_dir/boxplot_<dataset>_<metric>[_groups].<fmt>``.

    ``store``: a folder of figures by :func:`boxplot_key` (``imubench run``: the result cache's
    ``plots/``); a figure whose inputs are all unchanged is copied from there instead of drawn
    (matplotlib is then never imported), a new one is drawn and added."""
    colours = colours or colour_map([c for t in tables for c in t.columns])
    suffix = "_groups" if by_group else ""
    out = []
    for t in tables:
        path = Path(out_dir) / f"boxplot_{t.dataset}_{t.metric}{suffix}.{fmt}"
        stored, data = None, None
        if store is not None:
            key = boxplot_key(t, by_group, colours, fmt)
            stored = Path(store) / key[:2] / f"{key}.{fmt}"
            try:
                data = stored.read_bytes()
            except OSError:  # not drawn yet (or unreadable): draw it
                pass
        if data:
            atomic_write_bytes(path, data)
            out.append(path)
            continue
        boxplot(t, path, by_group, colours)
        if stored is not None:
            try:
                atomic_write_bytes(stored, path.read_bytes())
            except OSError:  # a store that cannot be written only costs the next run a drawing
                pass
        out.append(path)
    return out


# -- error over time ----------------------------------------------------------------------------
def error_series(trial, q_est: np.ndarray, metric: str) -> np.ndarray:
    """Per-sample error (deg) of an estimate on a trial for a metric (``total_aligned``: after
    the trial's constant heading offset is removed, as in the metric; NaN without reference)."""
    from ..core import quat as Q
    from ..core.metrics import error_angles, heading_offset

    q_ref = trial.quat_ref
    mask = trial.eval_mask & np.all(np.isfinite(q_ref), axis=1)
    if metric in ("total", "heading", "inclination"):
        ang = error_angles(q_est, q_ref)[metric]
    elif metric == "total_aligned":
        off = heading_offset(q_est, q_ref, mask)
        ang = error_angles(Q.mul(Q.from_heading(-off), q_est), q_ref)["total"]
    elif metric == "total_yawfree":
        ang = error_angles(Q.remove_heading(q_est), Q.remove_heading(q_ref))["total"]
    else:
        raise UsageError(f"unknown metric '{metric}'; valid metrics: {', '.join(METRICS)}")
    return np.degrees(ang)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Start and end (exclusive) indices of the True runs of a bool array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(int))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=False))


def timeseries_plot(trial, estimates: dict[str, np.ndarray], metric: str, path: str | Path,
                    rmse: dict[str, float] | None = None, colours: dict | None = None,
                    skipped: dict[str, str] | None = None, ymax: float | None = None,
                    seen: set[str] | None = None) -> Path:
    """Write :func:`timeseries_figure` to ``path``."""
    return _save(timeseries_figure(trial, estimates, metric, rmse, colours, skipped, ymax, seen), path)


def timeseries_figure(trial, estimates: dict[str, np.ndarray], metric: str, rmse: dict[str, float] | None = None,
                      colours: dict | None = None, skipped: dict[str, str] | None = None, ymax: float | None = None,
                      seen: set[str] | None = None):
    """Error over time of several estimates (label -> (N, 4)) on one trial; the evaluated
    samples (``eval_mask``: BROAD's motion phases, synthetic's post-rest part) shaded, samples
    without reference hatched; legend with each RMSE (``seen``: labels that saw this trial in
    training, marked †); ``ymax`` clips the y axis."""
    colours = colours or colour_map(estimates)
    t = trial.t - trial.t[0]
    fig, ax = _pyplot().subplots(figsize=(9.0, 4.0), dpi=110)
    for a, b in _runs(trial.eval_mask):
        ax.axvspan(t[a], t[b - 1], color="#fdf1c7", zorder=0, linewidth=0)
    gaps = ~np.all(np.isfinite(trial.quat_ref), axis=1)
    for a, b in _runs(gaps):
        ax.axvspan(t[a], t[b - 1], color="0.85", zorder=0, linewidth=0, hatch="//")
    stride = max(1, trial.n // 6000)
    for label, q in estimates.items():
        e = error_series(trial, q, metric)
        r = (rmse or {}).get(label)
        name = label + (DAGGER if label in (seen or ()) else "") + (
            f" (RMSE {r:.2f}°)" if r is not None and np.isfinite(r) else "")
        ax.plot(t[::stride], e[::stride], color=colours[label], linewidth=0.9, label=name)
    from matplotlib.patches import Patch
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Patch(facecolor="#fdf1c7", edgecolor="0.6", label="evaluated samples (eval_mask)"))
    if gaps.any():
        handles.append(Patch(facecolor="0.85", hatch="//", label="no reference"))
    ax.legend(handles=handles, fontsize=7, loc="upper left", ncol=2, frameon=False)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{metric} error (deg)")
    ax.set_xlim(t[0], t[-1])
    ax.set_ylim(bottom=0, top=ymax)
    ax.set_title(f"{trial.dataset}/{trial.name}: {METRICS[metric].description}", fontsize=9)
    if skipped:
        fig.text(0.01, 0.01, "not shown: " + "; ".join(f"{k} ({v})" for k, v in skipped.items()), fontsize=7,
                 color="0.35")
    ax.grid(alpha=0.3)
    fig.tight_layout(rect=(0, 0.03 if skipped else 0, 1, 1))
    return fig
