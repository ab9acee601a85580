"""A self-contained HTML report of a run (``imubench report RUN_DIR --html report.html``).

One file, no network: inline CSS, figures as PNG data URIs, no scripts. Sections: the run
(manifest summary: command, commit, versions, machine), the estimators (family, sensors,
look-ahead, gains), notes on leakage (trials seen in training), latency and heading, then per
dataset the error table, statistics, paired comparisons and boxplots, and the failed jobs.
"""
from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import tempfile
from pathlib import Path

import pandas as pd

from .. import __version__
from ..core.atomic import atomic_write_text
from ..core.errors import UsageError
from ..core.metrics import METRICS
from ..runner.rundir import SWEEP_JSON, read_bool, read_run
from .formats import marked_rows
from .plots import boxplot, colour_map
from .stats import SEED, STATS_NOTE, paired_rows, paired_tests, summary, summary_rows
from .tables import ErrorTable, build_tables, format_mean_ci, select_rows

__all__ = ["build_html", "write_html"]

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:2rem auto;max-width:1200px;
     padding:0 1rem;color:#222;line-height:1.4}
h1{font-size:1.6rem;margin-bottom:.2rem} h2{border-bottom:1px solid #ddd;padding-bottom:.2rem;margin-top:2.2rem}
h3{font-size:1.05rem;margin-top:1.4rem}
table{border-collapse:collapse;margin:.6rem 0;font-size:.86rem}
th,td{padding:.25rem .6rem;border-bottom:1px solid #e4e4e4;text-align:right;vertical-align:top}
th:first-child,td:first-child{text-align:left} thead th{border-bottom:2px solid #444}
tr.avg td{border-top:2px solid #444;font-style:italic} tr.sub td{color:#666;font-size:.78rem}
td.na{color:#999} td.failed{color:#b00020} td b{color:#0b6b2f}
caption{caption-side:top;text-align:left;font-weight:600;padding:.3rem 0}
.notes{font-size:.8rem;color:#444;margin:.2rem 0 1rem 0;padding-left:1.2rem}
dl.run{display:grid;grid-template-columns:max-content auto;gap:.15rem 1rem;font-size:.88rem}
dl.run dt{font-weight:600} dl.run dd{margin:0;font-family:ui-monospace,monospace;word-break:break-all}
.callout{background:#fff8e1;border-left:4px solid #f0b400;padding:.5rem .8rem;margin:.6rem 0;font-size:.88rem}
figure{margin:.8rem 0} figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.8rem;color:#555}
table.estimators td,table.estimators th,table.failures td{text-align:left}
"""


def _e(s) -> str:
    return html.escape(str(s), quote=True)


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _table_html(t: ErrorTable) -> str:
    keys = t.tuning_keys()
    body, foot = marked_rows(t, "html")
    out = [f'<table class="errors" data-dataset="{_e(t.dataset)}" data-metric="{_e(t.metric)}">',
           f"<caption>{_e(t.caption)}</caption>", "<thead><tr><th>" + _e(t.row_header) + "</th>"
           + "".join(f"<th>{_e(c)}</th>" for c in t.columns) + "</tr>",
           '<tr class="sub"><td>look-ahead</td>' + "".join(f"<td>{_e(t.lookahead_text(c))}</td>" for c in t.columns)
           + "</tr>",
           '<tr class="sub"><td>gains</td>' + "".join(f"<td>({keys[t.tuning_text(c)]})</td>" for c in t.columns)
           + "</tr></thead><tbody>"]
    for i, (name, row) in enumerate(zip(t.rows, body, strict=True)):
        cells = "".join(f'<td class="{_e(t.status[i, j])}">{c}</td>' for j, c in enumerate(row))
        out.append(f"<tr><td>{_e(name)}</td>{cells}</tr>")
    for label, cells in foot:
        out.append(f'<tr class="avg"><td>{_e(label)}</td>' + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    out.append("</tbody></table>")
    out.append('<ul class="notes">' + "".join(f"<li>{_e(n)}</li>" for n in t.notes) + "</ul>")
    return "\n".join(out)


def _plain_table(head: list[str], rows: list[list[str]], cls: str = "") -> str:
    return (f'<table class="{cls}"><thead><tr>' + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr></thead><tbody>"
            + "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in r) + "</tr>" for r in rows)
            + "</tbody></table>")


def _figure(t: ErrorTable, by_group: bool, colours: dict, tmp: Path) -> str:
    path = boxplot(t, tmp / f"{t.dataset}_{t.metric}_{int(by_group)}.png", by_group=by_group, colours=colours)
    what = "split by trial group" if by_group else "one box per estimator"
    cap = (f"{t.dataset}: per-trial {t.metric} error, {what}; boxes: median and quartiles, whiskers 1.5 IQR, "
           f"points: outliers.")
    return (f'<figure><img alt="{_e(cap)}" src="{_data_uri(path.read_bytes())}">'
            f"<figcaption>{_e(cap)}</figcaption></figure>")


def _run_section(run_dir: Path, manifest: dict, df: pd.DataFrame) -> str:
    env = manifest.get("environment", {})
    cfg = manifest.get("config", {})
    mach = env.get("machine", {})
    items = [
        ("run", manifest.get("run_id", run_dir.name)), ("status", manifest.get("status", "?")),
        ("started / finished", f"{manifest.get('started', '?')} / {manifest.get('finished', '?')}"),
        ("wall time", f"{manifest.get('wall_s', '?')} s"),
        ("command", " ".join(manifest.get("command") or [])),
        ("git commit", env.get("git_commit") or "unknown"), ("imubench", env.get("imubench", "?")),
        ("datasets", ", ".join(cfg.get("datasets", []))), ("data root", cfg.get("data_root") or "(default)"),
        ("executor", f"{cfg.get('executor', '?')} ({cfg.get('jobs', '?')} workers)"),
        ("jobs", f"{len(df)} ({int((df['status'] != 'ok').sum())} failed, {int(df['cached'].astype(bool).sum())} "
                 f"from cache)" if "cached" in df else str(len(df))),
        ("machine", f"{mach.get('platform', '?')}; {mach.get('cpu', '?')}; {mach.get('cores', '?')} cores; "
                    f"Python {mach.get('python', '?')}"),
        ("packages", ", ".join(f"{k} {v}" for k, v in env.get("packages", {}).items())),
    ]
    return ('<dl class="run">' + "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in items) + "</dl>")


def _estimator_section(df: pd.DataFrame, manifest: dict) -> str:
    head = ["Estimator", "family", "sensors", "heading", "causal", "look-ahead", "gains", "parameters", "checkpoint"]
    rows = []
    info = manifest.get("estimators", {})
    for label in dict.fromkeys(df["estimator"]):
        r = df[df["estimator"] == label].iloc[0]
        m = info.get(label, {})
        params = m.get("params")
        if params is None:
            try:
                params = json.loads(r.get("params") or "{}")
            except (TypeError, ValueError):
                params = {}
        la = int(r.get("lookahead_samples") or 0)
        rows.append([label, str(r.get("family", "?")), "9D" if read_bool(r.get("uses_mag")) else "6D",
                     "yes" if read_bool(r.get("estimates_heading")) else "no (n/a for heading metrics)",
                     "yes" if read_bool(r.get("causal", True)) else "no", f"{la} samples",
                     str(r.get("tuning", "")), ", ".join(f"{k}={v}" for k, v in params.items()) or "–",
                     str(m.get("checkpoint") or "–")])
    return _plain_table(head, rows, "estimators")


def _notes_section(df: pd.DataFrame) -> str:
    out = []
    seen = df[df["seen_in_training"].map(read_bool)] if "seen_in_training" in df else df.iloc[0:0]
    if len(seen):
        per = seen.groupby(["estimator", "dataset"])["trial"].apply(list)
        items = "".join(f"<li><b>{_e(e)}</b> on {_e(d)}: {len(ts)} trial(s) seen in training or validation "
                        f"({_e(', '.join(ts[:12]))}{' …' if len(ts) > 12 else ''})</li>" for (e, d), ts in per.items())
        out.append(f'<div class="callout leakage"><b>Leakage.</b> These results are not test results '
                   f"(marked † in the tables):<ul>{items}</ul></div>")
    else:
        out.append('<div class="callout leakage"><b>Leakage.</b> No estimator of this run saw any of these '
                   "trials in training.</div>")
    lat = []
    for label in dict.fromkeys(df["estimator"]):
        sub = df[df["estimator"] == label]
        la = int(sub["lookahead_samples"].fillna(0).iloc[0]) if "lookahead_samples" in sub else 0
        if la:
            fs = sorted({float(f) for f in sub["fs"].dropna()}) if "fs" in sub else []
            secs = ", ".join(f"{la / f:.3g} s at {f:g} Hz" for f in fs)
            lat.append(f"<li><b>{_e(label)}</b>: needs {la} future samples per output ({_e(secs)}): not real-time "
                       f"without that delay.</li>")
    out.append('<div class="callout latency"><b>Latency.</b> ' + (
        f"<ul>{''.join(lat)}</ul>" if lat else "Every estimator of this run is causal (no look-ahead).") + "</div>")
    six = [e for e in dict.fromkeys(df["estimator"])
           if not read_bool(df[df["estimator"] == e]["estimates_heading"].iloc[0])] if "estimates_heading" in df else []
    if six:
        out.append('<div class="callout heading"><b>Heading.</b> ' + _e(", ".join(six))
                   + " cannot observe heading (6D or yaw-free): their total and heading errors are n/a; compare "
                     "them by inclination or total_aligned.</div>")
    return "\n".join(out)


def _failures(df: pd.DataFrame) -> str:
    bad = df[df["status"] != "ok"]
    if bad.empty:
        return "<p>No job failed.</p>"
    rows = [[r["dataset"], r["trial"], r["estimator"], str(r.get("error", ""))[:300]] for _, r in bad.iterrows()]
    return _plain_table(["Dataset", "Trial", "Estimator", "Error"], rows, "failures")


def build_html(run_dir: str | Path, metric: str = "inclination", by: str = "trial",
               extra_metrics: tuple[str, ...] = (), estimators: list[str] | None = None, trials: str | None = None,
               datasets: list[str] | None = None, tags: list[str] | None = None,
               group_depth: int | None = None) -> str:
    """The report's HTML text for a run directory (tables for ``metric`` and ``extra_metrics``).

    ``estimators``, ``trials`` and ``datasets`` select rows as ``imubench report`` does
    (:func:`~imubench.report.tables.select_rows`): every section (jobs, estimators, notes, tables,
    figures, sweep, failures) shows only those; ``tags``/``group_depth`` as for the tables."""
    run_dir = Path(run_dir)
    df, manifest = read_run(run_dir)
    df = select_rows(df, estimators, trials, datasets)
    metrics = [metric] + [m for m in extra_metrics if m != metric]
    for m in metrics:
        if m not in METRICS:
            raise UsageError(f"unknown metric '{m}'; valid metrics: {', '.join(METRICS)}")
    colours = colour_map(df["estimator"].unique())
    run_id = manifest.get("run_id", run_dir.name)
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>imubench report: {_e(run_id)}</title><style>{CSS}</style></head><body>",
             f"<h1>imubench report: {_e(run_id)}</h1>",
             f"<p>{len(df)} jobs on {df['dataset'].nunique()} dataset(s), {df['trial'].nunique()} trial(s), "
             f"{df['estimator'].nunique()} estimator(s). Errors are RMSE in degrees over each trial's evaluated "
             f"samples; lower is better.</p>",
             '<h2 id="run">Run</h2>', _run_section(run_dir, manifest, df),
             '<h2 id="estimators">Estimators</h2>', _estimator_section(df, manifest),
             '<h2 id="notes">Leakage, latency and heading</h2>', _notes_section(df)]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for m in metrics:
            for t in build_tables(df, m, by=by, tags=tags, group_depth=group_depth):
                parts.append(f'<h2 id="{_e(t.dataset)}-{_e(m)}">{_e(t.dataset)}: {_e(METRICS[m].description)}</h2>')
                parts.append(_table_html(t))
                if (t.trial_status == "ok").any():
                    sh, sr = summary_rows(summary(t))
                    pt = paired_tests(t)
                    ph, pr = paired_rows(pt)
                    parts.append("<h3>Statistics over trials</h3>" + _plain_table(sh, sr, "summary"))
                    if len(pr):
                        parts.append("<h3>Paired comparisons</h3>" + _plain_table(ph, pr, "paired"))
                    parts.append(f'<p class="notes">{_e(STATS_NOTE.format(seed=SEED, m=len(pt)))}</p>')
                    parts.append(_figure(t, False, colours, tmp))
                    if any(t.trial_tags.get(x) for x in t.trials) and len(t.trials) > 2:
                        parts.append(_figure(t, True, colours, tmp))
    parts += _sweep_section(run_dir, list(dict.fromkeys(df["estimator"])), subset=bool(trials or datasets))
    parts += ['<h2 id="failures">Failed jobs</h2>', _failures(df),
              f'<p class="notes">Generated by imubench {_e(__version__)} on '
              f"{_dt.datetime.now().isoformat(timespec='seconds')} from {_e(run_dir)}.</p>", "</body></html>"]
    return "\n".join(parts) + "\n"


def _sweep_section(run_dir: Path, estimators: list[str], subset: bool = False) -> list[str]:
    """The sweep table (mean [95 % CI] per varied value and estimator, for the ``estimators``
    selected) and its line plot, when the run is an ``imubench sweep``; ``subset``: the report
    selects trials or datasets, which the sweep's summary (over all its trials) does not follow."""
    import json

    path = run_dir / SWEEP_JSON
    if not path.is_file():
        return []
    sw = json.loads(path.read_text())
    summ = pd.DataFrame(sw["summary"])
    ests = [e for e in dict.fromkeys(summ["estimator"]) if e in estimators]
    rows = []
    for spec in sw["values"]:
        row = [spec]
        for est in ests:
            r = summ[(summ["vary"] == spec) & (summ["estimator"] == est)]
            if r.empty:
                row.append("failed")
                continue
            r = r.iloc[0]
            row.append(format_mean_ci(r["mean"], r["ci_low"], r["ci_high"], int(r.get("seen_in_training", 0) or 0)))
        rows.append(row)
    out = [f'<h2 id="sweep">Sweep over {_e(sw["vary"])}</h2>',
           f'<p>{_e(sw["metric"])} error (RMSE, deg): mean [95 % bootstrap CI] over trials'
           + (f'; every run also applies {_e(", ".join(sw["base"]))}' if sw.get("base") else "")
           + "; † includes trials the estimator saw in training"
           + ("; over all the sweep's trials, not only the selected ones" if subset else "") + ".</p>",
           _plain_table([sw["vary"], *ests], rows, "sweep")]
    png = run_dir / f"sweep_{sw['metric']}.png"
    if png.is_file():
        out.append(f'<figure><img src="{_data_uri(png.read_bytes())}" alt="sweep over {_e(sw["vary"])}"></figure>')
    return out


def write_html(run_dir: str | Path, path: str | Path, **kwargs) -> Path:
    """Write :func:`build_html` to ``path``."""
    path = Path(path)
    atomic_write_text(path, build_html(run_dir, **kwargs))
    path.chmod(0o644)
    return path
