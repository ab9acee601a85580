"""`imubench tune`: grid-search an estimator's parameters; default, TAGP, per-trial and LOTO tables."""
from __future__ import annotations

import json
from pathlib import Path

import click
from rich.table import Table

from ..core.metrics import METRICS
from ..report.terminal import print_table
from .common import (
    CATALOG,
    DATASET_OPTION,
    console,
    csv_list,
    err_console,
    exit_without_teardown,
    plugin_option,
    user_errors,
)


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
@click.option("--estimators", "-e", "estimator", default=None,
              help="The estimator to tune: a registered name (see `imubench estimators`); one per run.")
@click.option("--estimator", "estimator_alias", default=None, hidden=True, help="Old spelling of --estimators.")
@click.option("--datasets", "-d", required=True, callback=csv_list,
              help="Comma-separated dataset specs (NAME or NAME:SPLIT).")
@click.option("--grid", "-g", "grid", multiple=True, required=True, metavar="PARAM=START:STOP:COUNT|V1,V2,...",
              help="Grid axis, repeatable (product of axes): beta=0.01:0.30:30, kp=0.5,1,2, tau=0.1:10:20:log.")
@click.option("--metric", type=click.Choice(list(METRICS)), default=None,
              help="Selection metric (default: total for 9D estimators, inclination for 6D).")
@click.option("--set", "set_", multiple=True, metavar="PARAM=VALUE",
              help="Parameter held fixed, repeatable (e.g. legacy_c=true).")
@click.option("--trials", "-t", default=None, help="Glob on trial names (comma-separated alternatives).")
@CATALOG
@DATASET_OPTION
@click.option("--data-root", type=click.Path(file_okay=False), default=None,
              help="Folder holding the real datasets (else $IMUBENCH_DATA, else datasets.toml).")
@click.option("--save", "save_path", type=click.Path(dir_okay=False), default=None,
              help="Write the TAGP setting to this parameter file under the labels NAME@tagp and NAME@tagp-DATASETS "
                   "(merged with its other entries): `imubench run --params FILE -e NAME,NAME@tagp`.")
@click.option("--results", "results_path", type=click.Path(dir_okay=False), default=None,
              help="Write the whole grid (every setting × trial error) as JSON.")
@click.option("--quiet", "-q", is_flag=True, help="Only the summary table.")
@plugin_option
@user_errors
def tune_cmd(estimator, estimator_alias, datasets, grid, metric, set_, trials, dataset_options, data_root, save_path,
             results_path, quiet, plugins) -> None:
    """Evaluate a parameter grid on every trial and report four choices of gains, each per trial:
    (a) the defaults, (b) the best common setting (TAGP), (c) each trial's optimum (a lower
    bound) and (d) the leave-one-trial-out cross-validated setting."""
    from ..tuning import STRATEGIES, STRATEGY_TITLES, save_params, saved_labels
    from ..tuning.api import provenance, tune

    estimator = estimator or estimator_alias
    if not estimator:
        raise click.UsageError("Missing option '--estimators' / '-e'.")
    if "," in estimator:
        raise click.BadParameter(f"tune takes one estimator, got {estimator!r}", param_hint="--estimators")

    fixed = _fixed_params(estimator, set_)
    # each trial's grid output is a fresh (N, 4, P) block of ~100 MB: with glibc's default
    # thresholds every one comes from a new mmap and faults its pages in again; kept, they are reused
    # (speed only, results unchanged)
    from ..training.memory import tune_malloc
    tune_malloc()
    with console.status("tuning", spinner="dots") as status:
        res = tune(estimator, datasets, grid, metric=metric, fixed=fixed, data_root=data_root, trials=trials,
                   dataset_options=dataset_options,
                   progress=lambda i, n, key: status.update(f"tuning {estimator}: trial {i}/{n} ({key})"))
    if not quiet:
        for s in STRATEGIES:
            print_table(console, _table(STRATEGY_TITLES[s], res.table(s), res.metrics, res.metric))
            console.print()
    summary = Table(title=f"{res.estimator}: {len(res.settings)} settings × {len(res.trials)} trials, "
                          f"selected by {res.metric} RMSE (deg), {res.elapsed_s:.1f} s", title_justify="left",
                    show_edge=False)
    for col in res.summary()[0]:
        summary.add_column(col, justify="left" if col in ("strategy", "setting") else "right")
    for row in res.summary():
        summary.add_row(*[f"{v:.3f}" if isinstance(v, float) else str(v) for v in row.values()])
    print_table(console, summary)
    if res.meta.get("skipped_no_mag"):
        err_console.print(f"note: {len(res.meta['skipped_no_mag'])} trials without magnetometer left out")
    if save_path:
        labels = saved_labels(res.estimator, datasets)
        p = save_params(save_path, {k: res.best_params() for k in labels}, {k: provenance(res) for k in labels})
        console.print(f"saved {res.best_params()} as {' and '.join(labels)} to {p} (use: imubench run --params {p} "
                      f"-e {res.estimator},{labels[0]})", highlight=False, soft_wrap=True)
    if results_path:
        Path(results_path).write_text(json.dumps(res.to_dict(), indent=1, default=str) + "\n")
        console.print(f"wrote the full grid to {results_path}")
    from ..core.parallel import close_pools
    close_pools()
    exit_without_teardown()  # every file is written and closed, the grid threads are stopped


def register(group: click.Group) -> None:
    group.add_command(tune_cmd)
