"""`imubench sweep`: error against a varied quantity (rate, sensor noise and bias, disturbances)."""
from __future__ import annotations

import shlex

import click
from rich.table import Table
from tabulate import tabulate

from ..core.atomic import atomic_write_text
from ..core.metrics import METRICS
from ..report.terminal import print_table
from ..runner.api import RunInterrupted
from ..runner.executors import EXECUTORS, stop_pool_server
from ..runner.rundir import SWEEP_CSV, SWEEP_MD
from ..sweep import sweep
from .common import (
    CATALOG,
    DATASET_OPTION,
    command_line,
    console,
    csv_list,
    exit_interrupted,
    job_progress,
    plugin_option,
    preloading,
    run_params,
    user_errors,
)


@click.command("sweep")
@click.option("--estimators", "-e", required=True, callback=csv_list,
              help="Comma-separated estimator names or labelled variants (NAME@TAG).")
@click.option("--datasets", "-d", required=True, callback=csv_list, help="Dataset specs, e.g. broad:test,synthetic.")
@click.option("--vary", required=True, help="NAME=V1,V2,…[UNIT], e.g. rate=50,100,200,286 or gyro_bias=0,0.5,1deg/s.")
@click.option("--with", "base", multiple=True,
              help="Extra transform applied in every run, repeatable (e.g. gyro_noise=0.01).")
@click.option("--trials", "-t", default=None, help="Glob on trial names (comma-separated alternatives).")
@CATALOG
@DATASET_OPTION
@click.option("--data-root", type=click.Path(file_okay=False), default=None,
              help="Folder holding the real datasets (else $IMUBENCH_DATA, else datasets.toml).")
@click.option("--set", "set_", multiple=True, metavar="EST.PARAM=VALUE",
              help="Estimator parameter by label, repeatable; overrides the same parameter from --params.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False, exists=True), default=None,
              help="JSON parameter file keyed by label (e.g. from `imubench tune --save`).")
@click.option("--metric", type=click.Choice(list(METRICS)), default="inclination", show_default=True,
              help="Metric of the table and plot.")
@click.option("--out", type=click.Path(file_okay=False), default=None, help="Run directory (default results/<run-id>).")
@click.option("--executor", type=click.Choice(EXECUTORS), default="process", show_default=True,
              help="Where jobs run: this process, a local process pool, or a Dask cluster.")
@click.option("--jobs", "-j", type=int, default=None, help="Worker processes (default: CPU count).")
@click.option("--no-cache", is_flag=True, help="Recompute every job (the result cache is used by default).")
@click.option("--timeout", type=float, default=None, help="Seconds per job before it is marked failed.")
@click.option("--resume", type=click.Path(file_okay=False, exists=True), default=None,
              help="Finish an interrupted sweep's run directory (give the sweep's other options as before).")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no table.")
@plugin_option
@user_errors
def sweep_cmd(estimators, datasets, vary, base, trials, dataset_options, data_root, set_, params_file, metric, out,
              executor, jobs, no_cache, timeout, resume, quiet, plugins) -> None:
    """Re-run the benchmark over transformed copies of each trial; table and plot of error vs value."""
    params = run_params(params_file, set_, estimators)
    command = command_line(click.get_current_context())
    progress, on_progress = job_progress("imubench sweep", quiet)
    on_progress, preloads = preloading(on_progress, _preload_summary)
    try:
        res = sweep(estimators, datasets, vary, metric=metric, base=list(base), out=out, trials=trials, params=params,
                    data_root=data_root, dataset_options=dataset_options, executor=executor, jobs=jobs,
                    cache=not no_cache, plugins=plugins, timeout=timeout, resume=resume, command=command,
                    progress=on_progress)
    except RunInterrupted as exc:
        _stop(progress)
        again = [c for c in command if c != "--resume" and c != str(resume)]
        exit_interrupted(exc, shlex.join([*again, "--resume", str(exc.run_dir)]))
    finally:
        _stop(progress)
        stop_pool_server()  # the jobs are done: its teardown would hold the output open after the exit
        for thread in preloads:
            thread.join()
    if quiet:
        _write_markdown(res)
        return
    table = res.table()
    rt = Table(title=f"{metric} error (RMSE, deg): mean [95 % CI] over trials, varying {res.name}")
    rt.add_column(res.name)
    for c in table.columns:
        rt.add_column(c, justify="right")
    for idx, row in table.iterrows():
        rt.add_row(idx, *[str(v) for v in row])
    if (res.summary["seen_in_training"] > 0).any():
        rt.caption = "† includes trials the estimator saw in training (or validation)"
    print_table(console, rt)
    _write_markdown(res)
    failed = int(res.summary["failed"].sum())
    console.print(f"{len(res.jobs)} jobs ({failed} failed); summary: {res.run_dir / SWEEP_CSV}, "
                  f"plot: {res.run_dir / f'sweep_{metric}.png'}", highlight=False)


def _preload_summary() -> None:
    """Import what a sweep needs once its jobs are done: pandas and scipy.stats (the summary's
    bootstrap intervals, ~1.5 s together) and matplotlib's pyplot (its plot, ~0.3-0.7 s)."""
    from ..report.plots import _pyplot
    from ..report.stats import _sps

    _sps()
    _pyplot()


def _stop(progress) -> None:
    if progress.live.is_started:                  # a bar never shown prints nothing (no stray newline)
        progress.stop()


def _write_markdown(res) -> None:
    table = res.table()
    md = tabulate(table.reset_index().values.tolist(), headers=[res.name, *table.columns], tablefmt="github")
    atomic_write_text(res.run_dir / SWEEP_MD, md + "\n")


def register(main: click.Group) -> None:
    main.add_command(sweep_cmd)
