"""Tables that fit the terminal: a number, an estimator name or a header is never cut.

A table wider than the terminal is split into several tables of whole columns, each repeating
the key column (the trial or name column); key names longer than a third of the width wrap at
``_``, ``-``, ``/`` or spaces. Text columns that allow wrapping (``no_wrap=False``) wrap at word
boundaries; nothing is ever shortened with an ellipsis.
"""
from __future__ import annotations

import copy
import re
from collections.abc import Iterable

from rich.console import Console
from rich.measure import Measurement
from rich.table import Table
from rich.text import Text

__all__ = ["fit_table", "print_table", "wrap_name", "column_groups", "split_text_table"]

MIN_KEY_WIDTH = 12
_BREAK = re.compile(r"(?<=[_\-/ ])")


def wrap_name(name: str, width: int) -> str:
    """``name`` broken into lines of at most ``width`` characters after ``_``, ``-``, ``/`` or a
    space (a part longer than ``width`` is split inside); unchanged when it fits."""
    if width < 1 or len(name) <= width:
        return name
    lines, line = [], ""
    for part in _BREAK.split(name):
        while len(part) > width:                       # no boundary inside: split the part itself
            if line:
                lines.append(line)
                line = ""
            lines.append(part[:width])
            part = part[width:]
        if len(line) + len(part) > width and line:
            lines.append(line)
            line = ""
        line += part
    if line:
        lines.append(line)
    return "\n".join(s.rstrip() for s in lines)


def column_groups(widths: list[int], key_width: int, width: int, per_column: int = 3,
                  frame: int = 4) -> list[list[int]]:
    """Greedy split of data columns (``widths``, cell widths) into consecutive groups that fit
    ``width`` next to a key column of ``key_width``; ``per_column`` is the padding and rule
    each column adds, ``frame`` the outer border. A column too wide alone gets a group of its own."""
    base = frame + key_width
    return _greedy(list(range(len(widths))), width,
                   lambda group: base + sum(widths[i] + per_column for i in group)) or [[]]


def _greedy(data: list[int], width: int, part_width) -> list[list[int]]:
    """Consecutive groups of the columns ``data``, each as wide as ``width`` allows by
    ``part_width(group)``; a column too wide alone gets a group of its own."""
    groups: list[list[int]] = []
    for i in data:
        if groups and part_width(groups[-1] + [i]) <= width:
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def _measure(console: Console, table: Table) -> int:
    return Measurement.get(console, console.options.update_width(10_000), table).minimum


def _subtable(table: Table, keep: list[int], part: str = "", last: bool = True) -> Table:
    """A copy of ``table`` with only the columns ``keep`` (indices), the title marked ``part``;
    the caption (notes) only under the ``last`` part."""
    sub = copy.copy(table)
    sub.columns = [copy.copy(table.columns[i]) for i in keep]
    for c, i in zip(sub.columns, keep, strict=True):
        c._cells = list(table.columns[i]._cells)
    sub.rows = list(table.rows)
    if part and table.title is not None:
        title = table.title if isinstance(table.title, Text) else Text.from_markup(str(table.title))
        sub.title = Text.assemble(title, f" ({part})")
    elif part:
        sub.title = part
    if not last:
        sub.caption = None
    return sub


def _parse_cells(console: Console, table: Table, columns) -> None:
    """Turn the ``columns``' markup strings into the Text that rich would render from them, once:
    otherwise every measurement and the printing parse the markup of every cell again. (A
    column's own ``highlight`` is newer than rich 13.0; the table's applies before.)"""
    for col in columns:
        highlight = getattr(col, "highlight", table.highlight)
        col._cells = [console.render_str(c, highlight=highlight) if isinstance(c, str) else c for c in col._cells]


def _width_model(console: Console, table: Table, keys: list[int], data: list[int], whole: int):
    """A function giving the minimum width of the part ``keys + group`` of ``table`` for a group of
    data columns, from one measurement per column: the key columns' width plus, per data column,
    its width measured alone, plus what joining it adds (the rule between columns, less the frame
    its lone measurement counted), measured once. None when the model misses ``whole``, the
    measured width of the whole table, as it would should rich add up widths otherwise."""
    key_w = _measure(console, _subtable(table, keys))
    alone = {i: _measure(console, _subtable(table, [i])) for i in data}
    join = _measure(console, _subtable(table, keys + data[:1])) - key_w - alone[data[0]]
    if key_w + sum(alone[i] + join for i in data) != whole:
        return None
    return lambda key_width, group: key_width + sum(alone[i] + join for i in group)


def fit_table(table: Table, width: int, console: Console | None = None, key_columns: int = 1) -> list[Table]:
    """``table`` as one or more tables, each at most ``width`` cells wide when nothing is cut.

    Columns keep their cells whole (``overflow="fold"`` and never an ellipsis); the first
    ``key_columns`` columns are repeated in every part. Each column is measured once
    (:func:`_width_model`); should the sum of those widths miss the whole table's, every
    candidate part is measured whole instead."""
    console = console or Console(width=width)
    for col in table.columns:
        col.overflow = "fold"
    _parse_cells(console, table, table.columns[key_columns:])
    whole = _measure(console, table)
    if whole <= width or len(table.columns) <= key_columns:
        _parse_cells(console, table, table.columns[:key_columns])
        return [table]
    keys = list(range(key_columns))
    data = list(range(key_columns, len(table.columns)))
    model = _width_model(console, table, keys, data, whole)
    key_limit = max(MIN_KEY_WIDTH, width // 3)
    for k in keys:                                     # long trial names wrap at their boundaries
        col = table.columns[k]
        col._cells = [wrap_name(c, key_limit) if isinstance(c, str) and "[" not in c else c for c in col._cells]
    _parse_cells(console, table, table.columns[:key_columns])
    if model is None:
        groups = _split(data, width, lambda group: _measure(console, _subtable(table, keys + group)))
    else:
        key_w = _measure(console, _subtable(table, keys))
        groups = _split(data, width, lambda group: model(key_w, group))
    if len(groups) == 1:
        return [table]
    n = len(groups)
    return [_subtable(table, keys + g, f"part {j + 1} of {n}", last=j == n - 1) for j, g in enumerate(groups)]


def _split(data: list[int], width: int, part_width) -> list[list[int]]:
    """:func:`_greedy` groups of ``data``; then the same number of columns in each group, when
    that fits too."""
    groups = _greedy(data, width, part_width)
    n = len(groups)
    size = -(-len(data) // n)
    even = [data[i:i + size] for i in range(0, len(data), size)]
    if len(even) == n and all(part_width(g) <= width for g in even):
        return even
    return groups


def print_table(console: Console, table: Table, key_columns: int = 1) -> None:
    """Print ``table`` on ``console``, split to the console's width (:func:`fit_table`): the CLI's
    consoles are made per command (``cli.common.CommandConsole``), so that is ``$COLUMNS`` or the
    terminal's width when the command runs."""
    width = console.width
    for part in fit_table(table, width, console, key_columns):
        console.print(part)


def split_text_table(head: list[str], rows: Iterable[list[str]], width: int,
                     key_columns: int = 1) -> list[tuple[list[str], list[list[str]]]]:
    """A plain text table (as tabulate prints it) split into ``(head, rows)`` parts of whole
    columns, each at most ``width`` characters wide, the key columns repeated."""
    rows = [list(r) for r in rows]

    def cell_width(j: int) -> int:
        return max([len(line) for c in [head[j], *(r[j] for r in rows)] for line in str(c).splitlines()] or [0])

    key_w = sum(cell_width(j) + 2 for j in range(key_columns))
    widths = [cell_width(j) for j in range(key_columns, len(head))]
    groups = column_groups(widths, key_w, width, per_column=2, frame=0)
    if len(groups) <= 1:
        return [(head, rows)]
    out = []
    for g in groups:
        cols = list(range(key_columns)) + [key_columns + i for i in g]
        out.append(([head[j] for j in cols], [[r[j] for j in cols] for r in rows]))
    return out
