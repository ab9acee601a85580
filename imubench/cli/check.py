"""`imubench check`: compare a run with a committed baseline (CI regression tables)."""
from __future__ import annotations

import sys
from pathlib import Path

import click

from ..report.baseline import (
    DEFAULT_ABS_TOLERANCE,
    DEFAULT_TOLERANCE,
    check_run,
    make_baseline,
    read_baseline,
    render_check,
    write_baseline,
)
from ..runner.rundir import read_run
from .common import EXIT_CHECK_FAILED, user_errors


@click.command("check")
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True))
@click.option("--baseline", "baseline_path", type=click.Path(dir_okay=False), required=True,
              help="The baseline JSON file (e.g. results/baseline.json).")
@click.option("--tolerance", type=click.FloatRange(min=0), default=None,
              help=f"Relative change that counts (default: the baseline's, else {DEFAULT_TOLERANCE}).")
@click.option("--abs-tolerance", type=click.FloatRange(min=0), default=None,
              help=f"Changes below this many degrees never count (default: the baseline's, else "
                   f"{DEFAULT_ABS_TOLERANCE}).")
@click.option("--update", is_flag=True, help="Rewrite the baseline from this run (deterministic estimators only; "
                                             "datasets the run lacks are kept).")
@click.option("--include-learned", is_flag=True, help="With --update: also record learned estimators.")
@click.option("--strict", is_flag=True, help="Also fail on improvements and on baseline datasets missing from the run.")
@click.option("--format", "fmt", type=click.Choice(["terminal", "markdown", "github", "csv", "json"]),
              default="terminal", show_default=True, help="Format of the findings table.")
@click.option("--limit", type=click.IntRange(min=0), default=50, show_default=True,
              help="Show at most this many findings (0: all).")
@click.option("--output", "-o", type=click.Path(dir_okay=False), default=None, help="Also write the table to FILE.")
@user_errors
def check_cmd(run_dir, baseline_path, tolerance, abs_tolerance, update, include_learned, strict, fmt, limit,
              output) -> None:
    """Compare RUN_DIR's per-trial metrics with a baseline; exit 1 on regressions.

    Regressions, failed or missing cells beyond the tolerance exit with status 1 and a table;
    improvements are listed (and fail only with --strict).
    """
    run_dir = Path(run_dir)
    df, manifest = read_run(run_dir)
    path = Path(baseline_path)
    if update:
        previous = read_baseline(path) if path.is_file() else None
        old_tol = (previous or {}).get("tolerance", {})
        rel = tolerance if tolerance is not None else old_tol.get("relative", DEFAULT_TOLERANCE)
        base = make_baseline(df, manifest, include_learned=include_learned, previous=previous, tolerance=rel,
                             abs_tolerance=abs_tolerance if abs_tolerance is not None
                             else old_tol.get("absolute_deg", DEFAULT_ABS_TOLERANCE))
        write_baseline(path, base)
        n = sum(len(m) for per in base["cells"].values() for c in per.values() for m in c.values())
        n_cells = sum(len(per) for ds in base["cells"].values() for per in ds.values())
        click.echo(f"baseline written: {path} ({n_cells} cells, {n} values; datasets {', '.join(base['cells'])})")
        if base["kept_from_previous"]:
            click.echo(f"kept from the previous baseline (not in this run): {', '.join(base['kept_from_previous'])}")
        if base["excluded_estimators"]:
            click.echo(f"not recorded (not deterministic; --include-learned to add): "
                       f"{', '.join(base['excluded_estimators'])}")
        return
    result = check_run(df, read_baseline(path), tolerance, abs_tolerance, manifest=manifest, strict=strict)
    text = render_check(result, fmt, limit=None if limit == 0 else limit)
    click.echo(text)
    if output:
        Path(output).write_text(render_check(result, fmt) + "\n", encoding="utf-8")
    if result.failed:
        sys.exit(EXIT_CHECK_FAILED)


def register(main: click.Group) -> None:
    main.add_command(check_cmd)
