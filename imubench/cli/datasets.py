"""`imubench datasets`: list, describe, verify, fetch and add datasets (logic in imubench.datasets)."""
from __future__ import annotations

import sys

import click
from rich.markup import escape
from rich.table import Table

from ..datasets.catalog import dataset_info, dataset_rows, trial_rows
from ..datasets.fetch import Download, FetchError, fetch_dataset
from ..datasets.table import FILLS, FORMATS
from ..datasets.table_entry import add_table_entry
from ..datasets.verify import verify_dataset
from ..report.terminal import print_table
from .common import CATALOG, DATASET_OPTION, EXIT_CHECK_FAILED, console, err_console, user_errors

DATA_ROOT = click.option("--data-root", type=click.Path(file_okay=False), default=None,
                         help="Folder holding the real datasets (else $IMUBENCH_DATA, else datasets.toml).")
STYLE = {"ok": "green", "info": "cyan", "warning": "yellow", "error": "bold red"}


def _list(data_root) -> None:
    table = Table(title="Datasets")
    for col in ("name", "present", "trials", "path", "catalogue", "description"):
        table.add_column(col, overflow="fold")
    for r in dataset_rows(data_root):
        present = "[green]yes[/]" if r["present"] else "[dim]no[/]"
        table.add_row(r["name"], present, "" if r["trials"] is None else str(r["trials"]), r["path"] or "",
                      r["catalog"], r["description"] or (r["error"] or ""))
    print_table(console, table)


@click.group("datasets", invoke_without_command=True)
@DATA_ROOT
@CATALOG
@click.pass_context
def datasets_group(ctx, data_root) -> None:
    """Datasets: `list` (default), `info NAME`, `verify NAME`, `fetch NAME`, `add NAME`."""
    if ctx.invoked_subcommand is None:
        user_errors(_list)(data_root)


@datasets_group.command("list")
@DATA_ROOT
@CATALOG
@user_errors
def list_cmd(data_root) -> None:
    """Registered datasets, whether each is present under the data root, and its trial count."""
    _list(data_root)


@datasets_group.command("info")
@click.argument("name")
@DATA_ROOT
@CATALOG
@click.option("--trials", "-t", default=None, help="Glob on trial names (comma-separated alternatives).")
@click.option("--no-trials", is_flag=True, help="Catalogue entry only; do not load trials.")
@user_errors
def info_cmd(name, data_root, trials, no_trials) -> None:
    """Citation, licence, source, layout, splits, and one row per trial (tags, duration, rate, sensors)."""
    info = dataset_info(name, data_root)
    console.print(f"[bold]{info['name']}[/]: {info['description']}", highlight=False)
    for key in ("citation", "licence", "homepage", "source", "layout", "path", "catalogue"):
        if info.get(key):
            console.print(f"  [bold]{key}:[/] {info[key]}", highlight=False, soft_wrap=True)
    for d in info["downloads"]:
        console.print(f"  [bold]download:[/] {d['url']}" + (f" (sha256 {d['sha256']})" if d.get("sha256") else ""),
                      highlight=False, soft_wrap=True)
    for rel, blob in info["git_blobs"].items():
        console.print(f"  [bold]file:[/] {rel} (git blob {blob})", highlight=False, soft_wrap=True)
    if info.get("manual"):
        console.print(f"  [bold]manual:[/] {info['manual']}", highlight=False, soft_wrap=True)
    if info["options"]:
        scalar = [k for k, v in info["options"].items() if isinstance(v, (bool, int, float, str))]
        hint = f" (change one: --dataset-option {info['name']}.{scalar[0]}=VALUE)" if scalar else ""
        console.print("  [bold]options:[/] " + escape(", ".join(f"{k}={v!r}" for k, v in info["options"].items()
                                                                 if v is not None) + hint), highlight=False,
                      soft_wrap=True)
    if not info["present"]:
        hint = f"; `imubench datasets fetch {info['name']}` downloads it" if info["downloads"] else ""
        console.print(f"  [yellow]not present locally[/] (expected at {info['path']}){hint}", highlight=False,
                      soft_wrap=True)
        return
    console.print("  [bold]splits:[/] " + (", ".join(f"{k} ({v})" for k, v in info["splits"].items()) or "none"),
                  highlight=False)
    if no_trials:
        return
    table = Table(title=f"{info['name']} trials")
    for col in ("#", "trial", "tags", "samples", "duration s", "rate Hz", "sensors", "reference", "splits"):
        table.add_column(col, overflow="fold")
    for r in trial_rows(name, data_root, trials):
        num = "" if r.get("number") is None else str(r["number"])
        if "error" in r:
            table.add_row(num, r["name"], f"[red]{r['error']}[/]", "", "", "", "", "", ",".join(r["splits"]))
            continue
        rate = f"{r['fs']:.1f}" + ("" if r["uniform"] else " (irregular)")
        ref = f"{r['ref_coverage']:.0%} {r['ref_frame']}"
        table.add_row(num, r["name"], ", ".join(r["tags"]), str(r["n"]), f"{r['duration_s']:.1f}", rate,
                      r["sensors"], ref, ",".join(r["splits"]))
    print_table(console, table)


@datasets_group.command("verify")
@click.argument("name")
@DATA_ROOT
@CATALOG
@click.option("--trials", "-t", default=None, help="Glob on trial names (comma-separated alternatives).")
@click.option("--all", "show_all", is_flag=True, help="Also list informational findings.")
@click.option("--no-checksums", is_flag=True, help="Skip comparing files with the published sha256 values.")
@DATASET_OPTION
@user_errors
def verify_cmd(name, data_root, trials, show_all, no_checksums, dataset_options) -> None:
    """Load every trial and tabulate problems: reference NaN spans, time gaps, duplicates, gyro
    clipping, non-unit quaternions, reference/IMU disagreement, modified files.
    Exit code 1 if a trial cannot be loaded or a file differs from the published one."""
    from ..core.names import canonical_name
    stray = sorted(set(dataset_options) - {canonical_name(name)})
    if stray:
        raise click.BadParameter(f"options for {', '.join(stray)}, but this verifies {name}",
                                 param_hint="--dataset-option")
    reports = verify_dataset(name, data_root, trials, checksums=not no_checksums,
                             options=dataset_options.get(canonical_name(name)))
    table = Table(title=f"{name}: {len(reports)} trials")
    for col in ("trial", "status", "samples", "duration s", "problems"):
        table.add_column(col, overflow="fold")
    for rep in reports:
        shown = [p for p in rep.problems if show_all or p.severity != "info"]
        text = "\n".join(f"[{STYLE[p.severity]}]{p.check}[/]: {p.message}" for p in shown)
        status = f"[{STYLE[rep.worst]}]{'failed' if rep.failed else rep.worst}[/]"
        table.add_row(rep.name, status, "" if rep.n is None else str(rep.n),
                      "" if rep.duration_s is None else f"{rep.duration_s:.1f}", text)
    print_table(console, table)
    failed = [r.name for r in reports if r.failed]
    if failed:
        err_console.print(f"[bold red]{len(failed)} trial(s) failed:[/] {', '.join(failed)}", highlight=False)
        sys.exit(EXIT_CHECK_FAILED)
    console.print(f"[green]{len(reports)} trials loaded[/]; "
                  f"{sum(r.worst == 'warning' for r in reports)} with warnings", highlight=False)


@datasets_group.command("fetch")
@click.argument("name")
@DATA_ROOT
@CATALOG
@click.option("--url", "urls", multiple=True, help="Download this URL instead of the official source (repeatable).")
@click.option("--sha256", "shas", multiple=True, help="Expected sha256 of each --url, in order.")
@click.option("--strip", type=int, default=0, show_default=True, help="Leading path components to drop (with --url).")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@user_errors
def fetch_cmd(name, data_root, urls, shas, strip, no_progress) -> None:
    """Download NAME from its official source (datasets.toml), resuming interrupted downloads,
    checking sha256, unpacking safely into the data root, and checking the published files'
    git blob ids where the catalogue lists them."""
    if shas and len(shas) != len(urls):
        raise click.UsageError("give one --sha256 per --url")
    downloads = [Download(url=u, sha256=(shas[i].lower() if shas else ""), strip=strip) for i, u in enumerate(urls)]
    try:
        res = fetch_dataset(name, data_root, downloads or None, progress=not no_progress)
    except FetchError as exc:
        err_console.print(f"[bold red]fetch failed:[/] {exc}", highlight=False, soft_wrap=True)
        sys.exit(EXIT_CHECK_FAILED)
    for url, path, sha in res.files:
        console.print(f"{url}\n  -> {path}\n  sha256 {sha}", highlight=False, soft_wrap=True)
    for rel, blob in res.blobs:
        console.print(f"[green]ok[/] {rel}: git blob {blob} (the published file)", highlight=False, soft_wrap=True)
    console.print(f"[green]{res.extracted} files[/] in {res.target}", highlight=False)


@datasets_group.command("add")
@click.argument("name")
@click.option("--files", required=True, metavar="GLOB", help="The recordings, one trial per file (named by its "
              "stem), e.g. 'recordings/*.csv'; relative to the current directory.")
@click.option("--time", "time_", metavar="COL:UNIT", help="Time column and its unit: s, ms, us or ns.")
@click.option("--fs", type=click.FloatRange(min=0, min_open=True), help="Sampling rate, Hz (instead of --time).")
@click.option("--acc", required=True, metavar="X,Y,Z:UNIT", help="Accelerometer columns and unit: m/s2 or g.")
@click.option("--gyr", required=True, metavar="X,Y,Z:UNIT", help="Gyroscope columns and unit: rad/s or deg/s.")
@click.option("--mag", metavar="X,Y,Z:UNIT", help="Magnetometer columns and unit: uT, nT, G or au.")
@click.option("--quat", metavar="A,B,C,D:ORDER:DIRECTION:FRAME",
              help="Reference quaternion columns; ORDER wxyz|xyzw, DIRECTION sensor_to_earth|earth_to_sensor, "
                   "FRAME ENU|NED|z-up|z-down (z-up/z-down: a vertical axis, arbitrary heading, as a "
                   "motion-capture room; defaults: wxyz, sensor_to_earth, ENU).")
@click.option("--mask", metavar="COL", help="Column whose nonzero rows are scored (default: all rows).")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default=None,
              help="File format (default: from the suffix).")
@click.option("--delimiter", default=None, help="Field separator of text files (default: ',' for csv, tab for tsv).")
@click.option("--axes", metavar="A,B,C", help="Axis remap, e.g. y,x,-z: imubench's x, y, z are these file axes.")
@click.option("--fill", type=click.Choice(FILLS), default="error", show_default=True,
              help="Rows with empty or NaN sensor cells: an error, or dropped (and counted).")
@user_errors
def add_cmd(name, files, time_, fs, acc, gyr, mag, quat, mask, fmt, delimiter, axes, fill) -> None:
    """Describe your recordings as dataset NAME in ./imubench.toml (a `table` entry) and check that
    they load; then `imubench datasets verify NAME`, `imubench run -e vqf -d NAME`."""
    if (time_ is None) == (fs is None):
        raise click.UsageError("give one of --time COL:UNIT and --fs HZ")
    res = add_table_entry(name, files=files, time=time_, fs=fs, acc=acc, gyr=gyr, mag=mag, quat=quat, mask=mask,
                          fmt=fmt, delimiter=delimiter, axes=axes, fill=fill)
    console.print(res.text, highlight=False, markup=False, soft_wrap=True)
    shown = ", ".join(res.trials[:5]) + (" …" if len(res.trials) > 5 else "")
    console.print(f"wrote [datasets.{res.name}] to {res.path}: {len(res.trials)} trial(s): {shown}",
                  highlight=False, markup=False, soft_wrap=True)
    console.print(f"next: imubench datasets verify {res.name}", highlight=False, soft_wrap=True)


def register(main: click.Group) -> None:
    main.add_command(datasets_group)
