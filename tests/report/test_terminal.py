"""Terminal tables never cut a number, an estimator name or a header, at any width."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner
from rich.console import Console
from rich.table import Table

from imubench.cli import main
from imubench.report import build_tables, rich_tables
from imubench.report.terminal import fit_table, split_text_table, wrap_name
from imubench.runner.rundir import write_metrics


def test_wrap_name_breaks_at_boundaries_and_keeps_every_character():
    name = "rotation_with_breaks_100hz"
    wrapped = wrap_name(name, 12)
    assert wrapped.splitlines() == ["rotation_", "with_breaks_", "100hz"]
    assert wrapped.replace("\n", "") == name
    assert wrap_name(name, 40) == name
    assert wrap_name("x" * 30, 12).replace("\n", "") == "x" * 30            # no boundary: split inside
    assert all(len(line) <= 12 for line in wrap_name("x" * 30, 12).splitlines())


def test_split_text_table_repeats_the_key_column_and_keeps_every_cell():
    head = ["Trial"] + [f"estimator_{i}" for i in range(10)]
    rows = [[f"trial_{k}"] + [f"{k + i / 7:.3f}" for i in range(10)] for k in range(4)]
    parts = split_text_table(head, rows, 60)
    assert len(parts) > 1
    assert [h[0] for h, _ in parts] == ["Trial"] * len(parts)
    assert sum(len(h) - 1 for h, _ in parts) == 10
    for h, r in parts:
        assert sum(len(c) + 2 for c in h) <= 60
        assert [row[0] for row in r] == [row[0] for row in rows]
    assert split_text_table(head, rows, 500) == [(head, rows)]


def _wide_table(n_cols: int) -> Table:
    t = Table(title="wide", caption="the note")
    t.add_column("Trial")
    for j in range(n_cols):
        t.add_column(f"madgwick9d@setting{j}", justify="right")
    for i in range(5):
        t.add_row(f"slow_rotation_with_breaks_{i}_100hz", *(f"{100 * i + j + 0.123:.3f}" for j in range(n_cols)))
    return t


@pytest.mark.parametrize("width", [60, 80, 120])
def test_fit_table_shows_every_cell_whole(width):
    console = Console(width=width, record=True, color_system=None)
    parts = fit_table(_wide_table(12), width, console)
    assert len(parts) > 1
    for p in parts:
        console.print(p)
    out = console.export_text()
    assert "…" not in out
    assert max(len(line) for line in out.splitlines()) <= width
    for j in range(12):
        assert f"madgwick9d@setting{j}" in out
        for i in range(5):
            assert f"{100 * i + j + 0.123:.3f}" in out
    assert out.count("the note") == 1                   # notes once, under the last part


def _part_columns(parts: list[Table]) -> list[list[str]]:
    return [[str(c.header) for c in p.columns] for p in parts]


@pytest.mark.parametrize("box", ["HEAVY_HEAD", "SIMPLE", "MINIMAL", None])
@pytest.mark.parametrize("width", [50, 80, 133])
def test_fit_table_from_column_widths_splits_as_measuring_every_part_would(monkeypatch, box, width):
    """The parts chosen from each column's width alone are those that measuring every candidate
    part whole chooses (the fallback), for boxes with and without rules and edges."""
    import rich.box

    from imubench.report import terminal

    def table() -> Table:
        t = _wide_table(11)
        t.box = getattr(rich.box, box) if box else None
        t.columns[3].header = "a much longer header than its cells"
        return t

    fast = fit_table(table(), width, Console(width=width))
    monkeypatch.setattr(terminal, "_width_model", lambda *args: None)
    assert _part_columns(fast) == _part_columns(fit_table(table(), width, Console(width=width)))


def test_fit_table_measures_each_column_once_not_each_candidate_part(monkeypatch):
    """Splitting a table of many columns costs a number of measurements linear in its columns
    (it was quadratic: every candidate part was measured whole)."""
    from imubench.report import terminal

    calls = []
    measure = terminal._measure
    monkeypatch.setattr(terminal, "_measure", lambda console, t: calls.append(len(t.columns)) or measure(console, t))
    parts = fit_table(_wide_table(40), 80, Console(width=80))
    assert len(parts) > 5
    assert len(calls) <= 40 + 4
    assert sum(calls) <= 3 * 41 + 2 * 40


@pytest.mark.parametrize("highlight", [False, True])
def test_print_table_renders_cells_as_rich_would(highlight):
    """Cells parsed once into Text print as rich prints their markup strings: same characters and
    styles (colour on), with the table's highlighting on or off."""
    from imubench.report.terminal import print_table

    def table() -> Table:
        t = Table(title="t", highlight=highlight)
        t.add_column("Trial")
        t.add_column("[b]madgwick[/b]", justify="right")
        t.add_column("vqf", justify="right")
        t.add_row("09_fast", "[bold]1.23[/bold]", "0.5 (ok)")
        t.add_row("10_slow", "2.00", "[red]failed[/red] 3")
        return t

    def out(show) -> str:
        console = Console(width=120, record=True, force_terminal=True, color_system="truecolor")
        show(console, table())
        return console.export_text(styles=True)

    assert out(lambda c, t: print_table(c, t)) == out(lambda c, t: c.print(t))


def test_fit_table_leaves_a_table_that_fits_alone():
    t = _wide_table(2)
    assert fit_table(t, 200) == [t]


@pytest.fixture
def twelve_estimator_run(run_dir, metrics, tmp_path):
    """The shared run with its 4 estimators relabelled 3 times: 12 columns."""
    df = pd.concat([metrics.assign(estimator=metrics["estimator"] + suffix) for suffix in ("", "@a", "@tuned")],
                   ignore_index=True)
    out = tmp_path / "twelve"
    out.mkdir()
    write_metrics(out, df)
    (out / "manifest.json").write_text((run_dir / "manifest.json").read_text())
    return out, df


def test_report_at_80_columns_prints_every_number(twelve_estimator_run):
    """`COLUMNS=80 imubench report DIR`, as a user types it: every value and name is whole."""
    out, df = twelve_estimator_run
    env = {**os.environ, "COLUMNS": "80", "NO_COLOR": "1"}
    cli = Path(sys.executable).with_name("imubench")
    res = subprocess.run([str(cli), "report", str(out), "--no-plots"],
                         capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    text = res.stdout
    assert "…" not in text
    assert max(len(line) for line in text.splitlines()) <= 80
    table = build_tables(df, "inclination")[0]
    for name in table.columns:
        assert name in text
    console = Console(width=80, record=True, color_system=None)
    for t in rich_tables([table]):
        for part in fit_table(t, 80, console):
            console.print(part)
    assert console.export_text() in text                 # the same split the CLI printed
    for col in table.columns:                            # every per-trial value, as the table formats it
        for trial in table.rows:
            assert table.cell_text(table.rows.index(trial), table.columns.index(col)) in text


def test_one_process_follows_columns_as_it_changes(twelve_estimator_run):
    """The CLI's consoles are made once, at import (with this suite's COLUMNS=200): a report
    printed in the same process at COLUMNS=80, then 120, then 80 again is split to each width,
    and the two 80-column outputs are the same."""
    out, _ = twelve_estimator_run
    printed = []
    for width in (80, 120, 80):
        res = CliRunner().invoke(main, ["report", str(out), "--no-plots"], env={"COLUMNS": str(width), "NO_COLOR": "1"})
        assert res.exit_code == 0, res.output
        assert max(len(line) for line in res.output.splitlines()) <= width and "…" not in res.output
        assert max(len(line) for line in res.output.splitlines()) > width - 25      # the width is used, too
        printed.append(res.output)
    parts = [int(re.search(r"part 1 of (\d+)", " ".join(text.split())).group(1)) for text in printed]
    assert parts[0] == parts[2] > parts[1] >= 2 and printed[0] == printed[2]
