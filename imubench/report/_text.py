"""One plain table (title, header, text rows, notes) in the report's text formats."""
from __future__ import annotations

import csv
import io
import shutil

from tabulate import tabulate

from ..core.errors import UsageError
from .formats import latex_escape
from .terminal import split_text_table

TEXT_FORMATS = ("terminal", "markdown", "github", "latex", "csv")


def emit_table(title: str, head: list[str], rows: list[list[str]], fmt: str, notes: list[str] = ()) -> str:
    """``rows`` of text cells under ``head`` as terminal/markdown/github/latex/csv text."""
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(head)
        w.writerows(rows)
        return buf.getvalue()
    if fmt == "latex":
        lines = [r"\begin{table*}[!ht]", f"\\caption{{{latex_escape(title)}}}", r"\centering",
                 f"\\begin{{tabular}}{{l{'c' * (len(head) - 1)}}}", r"\toprule",
                 " & ".join(f"\\textbf{{{latex_escape(h)}}}" for h in head) + r" \\", r"\midrule"]
        lines += [" & ".join(latex_escape(c) for c in row) + r" \\" for row in rows]
        lines += [r"\bottomrule", r"\end{tabular}"]
        if notes:
            lines += [r"\par\smallskip", r"\parbox{\textwidth}{\footnotesize "
                      + " \\\\\n".join(latex_escape(n) for n in notes) + "}"]
        return "\n".join(lines + [r"\end{table*}"])
    tf = {"terminal": "simple_outline", "markdown": "pipe", "github": "github"}.get(fmt)
    if tf is None:
        raise UsageError(f"unknown format '{fmt}'; valid formats: {', '.join(TEXT_FORMATS)}")
    if not rows:
        text = "(no rows)"
    elif fmt == "terminal":                              # whole columns per part, the first repeated
        width = shutil.get_terminal_size().columns
        text = "\n\n".join(tabulate(r, headers=h, tablefmt=tf, disable_numparse=True)
                            for h, r in split_text_table(head, rows, width))
    else:
        text = tabulate(rows, headers=head, tablefmt=tf, disable_numparse=True)
    top = title if fmt == "terminal" else f"**{title}**"
    tail = "\n".join(n if fmt == "terminal" else f"- {n}" for n in notes)
    return f"{top}\n\n{text}" + (f"\n\n{tail}" if tail else "")
