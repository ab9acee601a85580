"""`imubench report` (tables, statistics, HTML, run comparison) and `imubench plot` (figures)."""
from __future__ import annotations

import sys
from pathlib import Path

import click
import pandas as pd

from ..core.errors import UsageError
from ..core.metrics import METRICS
from ..report import BY, FORMATS, build_tables, render, rich_tables, write_boxplots
from ..report.tables import select_rows
from ..report.terminal import print_table
from ..runner.rundir import METRICS_CSV, read_metrics
from .common import CATALOG, EXIT_JOBS_FAILED, console, csv_list, plugin_option, user_errors

EXTENSIONS = {".md": "markdown", ".markdown": "markdown", ".tex": "latex", ".csv": "csv", ".json": "json",
              ".txt": "terminal", ".html": "html", ".htm": "html"}


def latest_run(results_dir: Path) -> Path:
    runs = sorted((p for p in results_dir.glob(f"*/{METRICS_CSV}")), key=lambda p: p.stat().st_mtime)
    if not runs:
        raise FileNotFoundError(f"no finished runs under {results_dir}/ (run `imubench run` first)")
    return runs[-1].parent


def _format_for(output: str | None, fmt: str | None) -> str:
    if fmt:
        return fmt
    if not output:
        return "terminal"
    ext = Path(output).suffix.lower()
    if ext not in EXTENSIONS:
        raise UsageError(f"{output}: cannot tell the format from '{ext or 'no extension'}'; use one of "
                         f"{', '.join(sorted(EXTENSIONS))} or --format")
    return EXTENSIONS[ext]


def _emit(text: str, output: str | None, what: str) -> None:
    if output:
        Path(output).parent.mkdir(parents=True, exist_ok=True)
        Path(output).write_text(text.rstrip("\n") + "\n", encoding="utf-8")
        click.echo(f"{what}: {output}")
    else:
        click.echo(text)


@click.command("report")
@click.argument("run_dir", required=False, type=click.Path(file_okay=False, exists=True))
@click.option("--format", "fmt", type=click.Choice(FORMATS), default=None,
              help="Output format (default terminal, or from --output's extension).")
@click.option("--metric", type=click.Choice(list(METRICS)), default="inclination", show_default=True,
              help="Metric of the tables.")
@click.option("--estimators", "-e", callback=csv_list, default=None,
              help="Only these estimator labels (comma-separated; globs like madgwick* allowed).")
@click.option("--trials", "-t", default=None, help="Glob on trial names (comma-separated alternatives).")
@click.option("--datasets", "-d", callback=csv_list, default=None, help="Only these datasets (comma-separated names).")
@click.option("--by", type=click.Choice(BY), default="trial", show_default=True,
              help="Rows: one per trial, per trial group (leading tags) or per tag.")
@click.option("--tags", callback=csv_list, default=None, help="With --by tag: the tags to show (comma-separated).")
@click.option("--group-depth", type=click.IntRange(min=1), default=None,
              help="With --by group: how many leading tags define a group (default: automatic).")
@click.option("--output", "-o", type=click.Path(dir_okay=False), default=None,
              help="Write to FILE; the format follows the extension (.md .tex .csv .json .txt .html).")
@click.option("--stats/--no-stats", default=False, show_default=True,
              help="Add per-estimator statistics (bootstrap CI) and paired Wilcoxon tests.")
@click.option("--exclude-seen", is_flag=True, help="Statistics without the trials an estimator saw in training.")
@click.option("--html", "html_path", type=click.Path(dir_okay=False), default=None,
              help="Write a self-contained HTML report (tables, statistics, figures, manifest) to FILE.")
@click.option("--compare", nargs=2, type=click.Path(file_okay=False, exists=True), default=None,
              metavar="RUN_A RUN_B", help="Diff table of two runs (B − A per trial and estimator).")
@click.option("--match", type=click.Choice(["label", "name"]), default="label", show_default=True,
              help="With --compare: pair estimators by label, or by name (default vs tuned gains).")
@click.option("--plots/--no-plots", default=True, show_default=True,
              help="Write a boxplot per dataset into the run directory.")
@click.option("--plot-format", type=click.Choice(["png", "svg", "pdf"]), default="png", show_default=True,
              help="File format of the boxplots.")
@plugin_option
@user_errors
def report_cmd(run_dir, fmt, metric, estimators, trials, datasets, by, tags, group_depth, output, stats, exclude_seen,
               html_path, compare, match, plots, plot_format, plugins) -> None:
    """Tables shaped like the paper's Tables 4–9 and boxplots like its Figures 14–18.

    RUN_DIR defaults to the newest run under ./results. With --compare RUN_A RUN_B, a diff
    table of two runs instead. --estimators, --trials and --datasets select rows of either. Exit
    code 3 (after the tables) when some of the run's jobs failed.
    """

    def select(df, strict=True):
        return select_rows(df, estimators, trials, datasets, strict=strict)

    if compare:
        from ..report.compare import compare_runs, render_comparison
        a, b = (Path(p) for p in compare)
        fmt = _format_for(output, fmt)
        if fmt == "html":
            raise UsageError("--compare writes text formats (terminal, markdown, github, latex, csv, json)")
        both = [read_metrics(a), read_metrics(b)]
        select(pd.concat(both, ignore_index=True))  # what neither run has is an error
        comps = compare_runs(select(both[0], False), select(both[1], False), metric, a.name, b.name, match=match)
        _emit(render_comparison(comps, fmt), output, "comparison")
        return
    run_dir = Path(run_dir) if run_dir else latest_run(Path("results"))
    df = select(read_metrics(run_dir))
    tables = build_tables(df, metric, by=by, tags=tags, group_depth=group_depth)
    quiet = html_path is not None and fmt is None and output is None   # only the HTML report was asked for
    fmt = _format_for(output, fmt)
    if fmt == "html":
        html_path, output, fmt, quiet = output, None, "terminal", True
    if html_path:
        from ..report.html import write_html
        write_html(run_dir, html_path, metric=metric, by=by, estimators=estimators, trials=trials, datasets=datasets,
                   tags=tags, group_depth=group_depth)
        click.echo(f"html report: {html_path}")
    if quiet:
        pass
    elif fmt == "terminal" and not output:
        for t in rich_tables(tables):
            print_table(console, t)
        if stats:
            click.echo(_stats_text(tables, "terminal", exclude_seen))
    else:
        text = render(tables, fmt, summaries=_summaries(tables, exclude_seen) if fmt == "json" else None)
        if stats and fmt != "json":
            text += "\n\n" + _stats_text(tables, fmt, exclude_seen)
        _emit(text, output, "table")
    if plots:
        for p in write_boxplots(tables, run_dir, plot_format, by_group=by == "group"):
            click.echo(f"boxplot: {p}")
    n_failed = int((df["status"] == "failed").sum()) if "status" in df.columns else 0
    if n_failed:
        click.echo(f"{n_failed} of {len(df)} jobs of {run_dir} failed (see the `error` column of metrics.csv)",
                   err=True)
        sys.exit(EXIT_JOBS_FAILED)


def _summaries(tables, exclude_seen):
    from ..report.stats import summary
    return {t.dataset: summary(t, exclude_seen) for t in tables}


def _stats_text(tables, fmt, exclude_seen) -> str:
    from ..report.stats import render_stats
    return "\n\n".join(render_stats(t, fmt, exclude_seen) for t in tables)


@click.command("plot")
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True))
@click.option("--trial", default=None, help="Error over time of this trial (needs a run with --save-estimates); "
                                            "without it: boxplots per dataset.")
@click.option("--dataset", default=None, help="The trial's dataset, where several runs' trials share a name.")
@click.option("--metric", type=click.Choice(list(METRICS)), default="inclination", show_default=True,
              help="Metric of the figures.")
@click.option("--estimators", "-e", callback=csv_list, default=None, help="Only these estimator labels.")
@click.option("--by-group", is_flag=True, help="Boxplots: one cluster of boxes per trial group.")
@click.option("--output", "-o", type=click.Path(dir_okay=False), default=None,
              help="Figure file (.png .svg .pdf); default: into RUN_DIR.")
@click.option("--format", "fmt", type=click.Choice(["png", "svg", "pdf"]), default="png", show_default=True,
              help="File format when writing into RUN_DIR.")
@click.option("--ymax", type=float, default=None, help="Clip the error axis at this value (deg).")
@CATALOG
@click.option("--data-root", type=click.Path(file_okay=False), default=None,
              help="Folder holding the real datasets, for --trial (default: the run's data root).")
@plugin_option
@user_errors
def plot_cmd(run_dir, trial, dataset, metric, estimators, by_group, output, fmt, ymax, data_root, plugins) -> None:
    """Figures of a run: error over time of one trial (--trial), or boxplots per dataset."""
    if trial:
        from ..report.timeseries import plot_trial
        path = plot_trial(run_dir, trial, dataset=dataset, metric=metric, out=output, data_root=data_root, fmt=fmt,
                          estimators=estimators, ymax=ymax)
        click.echo(f"figure: {path}")
        return
    df = read_metrics(run_dir)
    if dataset:
        df = df[df["dataset"] == dataset]
    if estimators:
        df = df[df["estimator"].isin(estimators)]
    if df.empty:
        raise UsageError("nothing to plot: no rows match --dataset/--estimators")
    tables = build_tables(df, metric, by="group" if by_group else "trial")
    if output:
        if len(tables) > 1:
            raise UsageError(f"--output names one file, but the run has {len(tables)} datasets: pass --dataset")
        from ..report.plots import boxplot
        paths = [boxplot(tables[0], output, by_group=by_group)]
    else:
        paths = write_boxplots(tables, run_dir, fmt, by_group=by_group)
    for p in paths:
        click.echo(f"figure: {p}")


def register(main: click.Group) -> None:
    main.add_command(report_cmd)
    main.add_command(plot_cmd)
