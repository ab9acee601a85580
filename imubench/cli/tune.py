"""`imubench tune`: grid-search an estimator's parameters; default, TAGP, per-trial and LOTO tables."""
from __future__ import annotations

import json
from pathlib import Path

import click
from rich.table import Table

from ..core.metrics import METRICS
from .common import CATALOG, console, csv_list, err_console, user_errors


def _fixed_params(estimator: str, items: tuple[str, ...]) -> dict:
    from ..tuning.grid import parse_value
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise click.BadParameter(f"{item!r}: expected PARAM=VALUE", param_hint="--set")
        prefix, dot, name = key.strip().rpartition(".")
        if dot and prefix.lower() != estimator.lower():
            raise click.BadParameter(f"{item!r} is for estimator '{prefix}', not '{estimator}'", param_hint="--set")
        out[name] = parse_value(value)
    return out


def _table(title: str, rows: list[dict], metrics: tuple[str, ...], selected: str) -> Table:
    t = Table(title=title, title_justify="left", show_edge=False)
    for col in rows[0]:
        style = "bold" if col == selected else None
        t.add_column(col, justify="left" if col == "trial" else "right", style=style)
    for i, row in enumerate(rows):
        cells = []
        for col, v in row.items():
            cells.append(f"{v:.3f}" if col in metrics and isinstance(v, float) else ("" if v is None else str(v)))
        t.add_row(*cells, end_section=(i == len(rows) - 2))
    return t


@click.command("tune")
@click.option("--estimator", "-e", required=True, help="Registered estimator name (see `imubench estimators`).")
@click.option("--datasets", "-d", required=True, callback=csv_list, help="Comma-separated dataset specs (NAME or NAME:SPLIT).")
@click.option("--grid", "-g", "grid", multiple=True, required=True, metavar="PARAM=START:STOP:COUNT|V1,V2,...",
              help="Grid axis, repeatable (product of axes): beta=0.01:0.30:30, kp=0.5,1,2, tau=0.1:10:20:log.")
@click.option("--metric", "-m", type=click.Choice(list(METRICS)), default=None,
              help="Selection metric (default: total for 9D estimators, inclination for 6D).")
@click.option("--set", "set_", multiple=True, metavar="PARAM=VALUE", help="Parameter held fixed, repeatable (e.g. legacy_c=true).")
@click.option("--trials", "-t", default=None, help="Glob on trial names (comma-separated alternatives).")
@CATALOG
@click.option("--data-root", type=click.Path(file_okay=False), default=None, help="Folder holding the real datasets.")
@click.option("--save", "save_path", type=click.Path(dir_okay=False), default=None,
              help="Write the TAGP setting to this parameter file (merged with its other estimators) for `imubench run --params`.")
@click.option("--results", "results_path", type=click.Path(dir_okay=False), default=None,
              help="Write the whole grid (every setting × trial error) as JSON.")
@click.option("--quiet", "-q", is_flag=True, help="Only the summary table.")
@user_errors
def tune_cmd(estimator, datasets, grid, metric, set_, trials, data_root, save_path, results_path, quiet) -> None:
    """Evaluate a parameter grid on every trial and report four choices of gains, each per trial:
    (a) the defaults, (b) the best common setting (TAGP), (c) each trial's optimum (a lower
    bound) and (d) the leave-one-trial-out cross-validated setting."""
    from ..tuning import STRATEGIES, STRATEGY_TITLES, save_params
    from ..tuning.api import provenance, tune

    fixed = _fixed_params(estimator, set_)
    with console.status("tuning", spinner="dots") as status:
        res = tune(estimator, datasets, grid, metric=metric, fixed=fixed, data_root=data_root, trials=trials,
                   progress=lambda i, n, key: status.update(f"tuning {estimator}: trial {i}/{n} ({key})"))
    if not quiet:
        for s in STRATEGIES:
            console.print(_table(STRATEGY_TITLES[s], res.table(s), res.metrics, res.metric))
            console.print()
    summary = Table(title=f"{res.estimator}: {len(res.settings)} settings × {len(res.trials)} trials, "
                          f"selected by {res.metric} RMSE (deg), {res.elapsed_s:.1f} s", title_justify="left",
                    show_edge=False)
    for col in res.summary()[0]:
        summary.add_column(col, justify="left" if col in ("strategy", "setting") else "right")
    for row in res.summary():
        summary.add_row(*[f"{v:.3f}" if isinstance(v, float) else str(v) for v in row.values()])
    console.print(summary)
    if res.meta.get("skipped_no_mag"):
        err_console.print(f"note: {len(res.meta['skipped_no_mag'])} trials without magnetometer left out")
    if save_path:
        p = save_params(save_path, {res.estimator: res.best_params()}, {res.estimator: provenance(res)})
        console.print(f"saved {res.estimator} {res.best_params()} to {p} (use: imubench run --params {p})")
    if results_path:
        Path(results_path).write_text(json.dumps(res.to_dict(), indent=1, default=str) + "\n")
        console.print(f"wrote the full grid to {results_path}")


def register(group: click.Group) -> None:
    group.add_command(tune_cmd)
