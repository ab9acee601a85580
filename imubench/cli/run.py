"""`imubench run`: run estimators over datasets, print the per-trial table, write the run directory."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import click
from click.core import ParameterSource

from ..core.metrics import METRICS
from ..runner.api import RunInterrupted, run
from ..runner.executors import EXECUTORS, stop_pool_server
from .common import (
    CATALOG,
    DATASET_OPTION,
    EXIT_JOBS_FAILED,
    command_line,
    console,
    csv_list,
    err_console,
    exit_interrupted,
    exit_without_teardown,
    job_progress,
    plugin_option,
    preloading,
    run_params,
    user_errors,
)


@click.command("run")
@click.option("--estimators", "-e", callback=csv_list,
              help="Comma-separated estimator names (see `imubench estimators`); NAME@TAG adds a labelled variant "
                   "(madgwick,madgwick@tuned), whose parameters --set/--params key by that label.")
@click.option("--datasets", "-d", callback=csv_list,
              help="Comma-separated dataset specs: NAME or NAME:SPLIT (e.g. broad:test).")
@click.option("--trials", "-t", default=None, help="Glob on trial names (comma-separated alternatives).")
@CATALOG
@DATASET_OPTION
@click.option("--data-root", type=click.Path(file_okay=False), default=None,
              help="Folder holding the real datasets (else $IMUBENCH_DATA, else datasets.toml).")
@click.option("--out", type=click.Path(file_okay=False), default=None, help="Run directory (default results/<run-id>).")
@click.option("--set", "set_", multiple=True, metavar="EST.PARAM=VALUE",
              help="Estimator parameter by label, repeatable: --set madgwick.beta=0.03 --set madgwick@tuned.beta=0.05; "
                   "overrides the same parameter from --params (a note says so).")
@click.option("--params", "params_file", type=click.Path(dir_okay=False, exists=True), default=None,
              help="JSON parameter file keyed by label (e.g. from `imubench tune --save`: NAME@tagp); entries for "
                   "labels not in the run are ignored.")
@click.option("--executor", type=click.Choice(EXECUTORS), default="process", show_default=True,
              help="Where jobs run: this process, a local process pool, or a Dask cluster.")
@click.option("--jobs", "-j", type=int, default=None, help="Worker processes (default: CPU count).")
@click.option("--scheduler", default=None, help="Dask scheduler address tcp://HOST:PORT (with --executor dask).")
@click.option("--no-cache", is_flag=True, help="Recompute every job (the result cache is used by default).")
@click.option("--save-estimates", is_flag=True, help="Also write per-sample quaternions (compressed .npz).")
@click.option("--timeout", type=float, default=None, help="Seconds per job before it is marked failed.")
@click.option("--resume", type=click.Path(file_okay=False, exists=True), default=None,
              help="Finish an interrupted run directory (--executor, --jobs, --scheduler may move it elsewhere).")
@click.option("--metric", type=click.Choice(list(METRICS)), default="inclination", show_default=True,
              help="Metric of the printed table.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no table.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Write one JSON line per finished job.")
@plugin_option
@user_errors
def run_cmd(estimators, datasets, trials, dataset_options, data_root, out, set_, params_file, executor, jobs,
            scheduler, no_cache, save_estimates, timeout, resume, metric, quiet, log_path, plugins) -> None:
    """Run every estimator on every selected trial and print the per-trial error table.

    Exit code 0 when all jobs succeeded, 3 when any job failed (the rest still ran); stopped
    before the end (finished jobs kept, resumable): 130 on SIGINT, 143 on SIGTERM, 4 when the
    Dask scheduler was lost or no worker connected within --timeout.
    """
    if resume is None and not (estimators and datasets):
        raise click.UsageError("--estimators and --datasets are required (or --resume RUN_DIR)")
    params = run_params(params_file, set_, estimators)
    log_fh = open(log_path, "a") if log_path else None

    def log(row):
        if log_fh:
            log_fh.write(json.dumps(row, default=str) + "\n")
            log_fh.flush()

    progress, on_progress = job_progress("imubench run", quiet)
    on_progress, preloads = preloading(on_progress, _preload_report)

    try:
        if click.get_current_context().get_parameter_source("executor") is ParameterSource.DEFAULT:
            executor = None  # a resumed run keeps its own executor unless one is given
        df = run(estimators or [], datasets or [], trials=trials, data_root=data_root, params=params,
                 executor=executor, jobs=jobs, scheduler=scheduler, cache=not no_cache,
                 save_estimates=save_estimates, timeout=timeout, out=out, resume=resume, plugins=plugins,
                 dataset_options=dataset_options,
                 command=command_line(click.get_current_context()), progress=on_progress, log=log,
                 notice=lambda msg: err_console.print(f"[yellow]note:[/] {msg}", highlight=False, soft_wrap=True))
    except RunInterrupted as exc:
        progress.stop()
        exit_interrupted(exc)
    finally:
        progress.stop()
        if log_fh:
            log_fh.close()
        stop_pool_server()  # the jobs are done: its teardown would hold the output open after the exit
    # the report modules (pandas) only now: with jobs to compute they were imported while the
    # workers ran (preloading), the parent's start-up is then only what planning needs
    from ..report.formats import rich_tables
    from ..report.plots import write_boxplots  # matplotlib only when a figure's inputs changed
    from ..report.tables import build_tables
    from ..report.terminal import print_table

    run_dir = Path(df.attrs["run_dir"])
    tables = build_tables(df, metric)

    for thread in preloads:
        thread.join()

    cache_dir = df.attrs.get("cache_dir")
    plots = write_boxplots(tables, run_dir, store=Path(cache_dir) / "plots" if cache_dir else None)
    if not quiet:
        for t in rich_tables(tables):
            print_table(console, t)
    if "data_warnings" in df.columns:
        warned = df[df["data_warnings"].fillna("").astype(str) != ""].drop_duplicates(["dataset", "trial"])
        for _, r in warned.iterrows():
            err_console.print(f"[yellow]data warning[/] {r['dataset']}/{r['trial']}: {r['data_warnings']}",
                              highlight=False, soft_wrap=True)
    failed = df[df["status"] == "failed"]
    for _, r in failed.iterrows():
        err_console.print(f"[red]failed[/] {r['dataset']}/{r['trial']} {r['estimator']}: {r['error']}", highlight=False)
    shown = _shown(run_dir)
    console.print(f"{len(df)} jobs ({int(df['cached'].sum())} from cache, {len(failed)} failed); "
                  f"results: {shown / 'metrics.csv'}, manifest: {shown / 'manifest.json'}", highlight=False,
                  soft_wrap=True)
    for p in plots:
        console.print(f"boxplot: {shown / Path(p).name}", highlight=False, soft_wrap=True)
    exit_without_teardown()  # every file is written and closed
    if len(failed):
        sys.exit(EXIT_JOBS_FAILED)


def _preload_report() -> None:
    """Import what the end of a run needs: the table modules (pandas, pyarrow, tabulate: ~0.5 s)
    first, then matplotlib's pyplot (~0.3-0.7 s)."""
    from ..report import formats, terminal  # noqa: F401 - imported for the later `from` imports
    from ..report.plots import _pyplot

    _pyplot()


def _shown(path: Path) -> Path:
    """``path`` relative to the working directory when it lies below it (as the user typed it)."""
    try:
        return Path(path).resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        return Path(path)


def register(main: click.Group) -> None:
    main.add_command(run_cmd)
