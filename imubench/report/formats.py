"""Rendering of :class:`~imubench.report.tables.ErrorTable`: terminal (rich), markdown, GitHub
markdown, LaTeX (booktabs ``table*``, compiles with pdflatex), CSV and JSON.

The best value per row (and per average row) is highlighted in each format's way; every tie is.
"""
from __future__ import annotations

import io
import json
import math
import unicodedata

import numpy as np
import pandas as pd
from tabulate import tabulate

from ..core.errors import UsageError
from .tables import DAGGER, ErrorTable

__all__ = ["FORMATS", "render", "rich_tables", "to_json", "marked_rows", "latex_escape"]

FORMATS = ("terminal", "markdown", "github", "latex", "csv", "json")


_BOLD = {"latex": "\\textbf{{{}}}", "terminal": "[bold green]{}[/]", "html": "<b>{}</b>"}


def marked_rows(t: ErrorTable, fmt: str) -> tuple[list[list[str]], list[tuple[str, list[str]]]]:
    """Body cells and footer rows as text, best per row highlighted in ``fmt``'s way."""
    bold = _BOLD.get(fmt, "**{}**")
    best = t.best_mask(t.values, t.status == "ok")
    body = [[bold.format(t.cell_text(i, j)) if best[i, j] else t.cell_text(i, j) for j in range(len(t.columns))]
            for i in range(len(t.rows))]
    foot = []
    for label, avg in t.average_rows():
        b = t.best_mask(avg[None, :], np.isfinite(avg)[None, :])[0]
        text = t.average_text(label, avg)
        foot.append((label, [bold.format(x) if b[j] else x for j, x in enumerate(text)]))
    return body, foot


_LATEX_CHARS = {
    "\\": r"\textbackslash{}", "_": r"\_", "%": r"\%", "&": r"\&", "#": r"\#", "$": r"\$", "{": r"\{", "}": r"\}",
    "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "|": r"$|$", "<": r"$<$", ">": r"$>$",
    "†": r"$^\dagger$", "·": r"$\cdot$", "√": r"$\surd$", "²": r"$^2$", "³": r"$^3$", "°": r"$^\circ$",
    "±": r"$\pm$", "×": r"$\times$", "≤": r"$\leq$", "≥": r"$\geq$", "≈": r"$\approx$", "→": r"$\to$",
    "–": "--", "—": "---", "−": "$-$", "’": "'", "‘": "`", "“": "``", "”": "''", "…": r"\ldots{}", "µ": r"$\mu$",
    "α": r"$\alpha$", "β": r"$\beta$", "γ": r"$\gamma$", "δ": r"$\delta$", "ε": r"$\epsilon$", "ζ": r"$\zeta$",
    "η": r"$\eta$", "θ": r"$\theta$", "κ": r"$\kappa$", "λ": r"$\lambda$", "μ": r"$\mu$", "ν": r"$\nu$",
    "π": r"$\pi$", "ρ": r"$\rho$", "σ": r"$\sigma$", "τ": r"$\tau$", "φ": r"$\phi$", "ψ": r"$\psi$",
    "ω": r"$\omega$", "Δ": r"$\Delta$", "Ω": r"$\Omega$", "⊗": r"$\otimes$", "⁻": r"$^-$", "¹": r"$^1$",
}


def latex_escape(s: str) -> str:
    """Text -> LaTeX that compiles with pdflatex (specials escaped, common Unicode as math)."""
    out = []
    for ch in str(s):
        if ch in _LATEX_CHARS:
            out.append(_LATEX_CHARS[ch])
        elif ord(ch) < 128:
            out.append(ch)
        else:
            plain = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode()
            out.append(plain or "?")
    return "".join(out)


def _latex(t: ErrorTable) -> str:
    body, foot = marked_rows(t, "latex")
    fix = lambda c: c.replace(DAGGER, r"$^\dagger$").replace("–", "--")  # noqa: E731
    keys = t.tuning_keys()
    ncol = len(t.columns)
    lines = [r"% imubench table: needs \usepackage{booktabs} (the paper's table* layout)",
             r"\begin{table*}[!ht]",
             f"\\caption{{{latex_escape(t.caption)}.\\label{{tab:{_label(t)}}}}}",
             r"\centering",
             f"\\begin{{tabular}}{{l{'c' * ncol}}}",
             r"\toprule",
             f"\\textbf{{{t.row_header}}} & "
             + " & ".join(f"\\textbf{{{latex_escape(c)}}}" for c in t.columns) + r" \\",
             r"{\footnotesize look-ahead} & " + " & ".join(
                 f"{{\\footnotesize {latex_escape(t.lookahead_text(c))}}}" for c in t.columns) + r" \\",
             r"{\footnotesize gains} & " + " & ".join(
                 f"{{\\footnotesize ({keys[t.tuning_text(c)]})}}" for c in t.columns) + r" \\",
             r"\midrule"]
    for name, row in zip(t.rows, body, strict=True):
        lines.append(f"\\textbf{{{latex_escape(name)}}} & " + " & ".join(fix(c) for c in row) + r" \\")
    lines.append(r"\midrule")
    for label, cells in foot:
        lines.append(f"\\textbf{{{latex_escape(label)}}} & " + " & ".join(fix(c) for c in cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if t.notes:
        lines += [r"\par\smallskip", r"\parbox{\textwidth}{\footnotesize",
                  " \\\\\n".join(latex_escape(n) for n in t.notes) + "}"]
    lines.append(r"\end{table*}")
    return "\n".join(lines)


def _label(t: ErrorTable) -> str:
    raw = f"{t.dataset}-{t.metric}" + ("" if t.by == "trial" else f"-{t.by}")
    return "".join(ch if ch.isalnum() or ch in "-:." else "-" for ch in raw)


def render(tables: list[ErrorTable], fmt: str = "markdown", summaries: dict | None = None) -> str:
    """Text of the tables in ``fmt`` (one of :data:`FORMATS`; ``terminal`` is rich's rendering as
    plain text — use :func:`rich_tables` to print in colour). ``summaries`` ({dataset: summary
    frame} from :func:`imubench.report.stats.summary`) is added to the JSON output."""
    if fmt not in FORMATS:
        raise UsageError(f"unknown format '{fmt}'; valid formats: {', '.join(FORMATS)}")
    if fmt == "terminal":
        from rich.console import Console
        buf = io.StringIO()
        console = Console(file=buf, width=200, color_system=None)
        for table in rich_tables(tables):
            console.print(table)
        return buf.getvalue()
    if fmt == "json":
        return json.dumps([to_json(t, (summaries or {}).get(t.dataset)) for t in tables], indent=2, ensure_ascii=False)
    parts = []
    for t in tables:
        if fmt in ("markdown", "github"):
            body, foot = marked_rows(t, fmt)
            rows = [[r] + c for r, c in zip(t.rows, body, strict=True)] + [[f"**{label}**"] + c for label, c in foot]
            text = tabulate(rows, headers=[t.row_header] + t.columns, disable_numparse=True,
                            tablefmt="pipe" if fmt == "markdown" else "github",
                            colalign=("left",) + ("right",) * len(t.columns))
            parts.append(f"**{t.caption}**\n\n{text}\n\n" + "\n".join(f"- {n}" for n in t.notes))
        elif fmt == "latex":
            parts.append(_latex(t))
        elif fmt == "csv":
            frame = t.to_frame()
            frame.insert(0, "dataset", t.dataset)
            parts.append(frame.rename_axis(t.row_header.lower()).to_csv())
    return "\n\n".join(parts)


def to_json(t: ErrorTable, summary: pd.DataFrame | None = None) -> dict:
    """A table as plain data (values None where a cell has no number)."""
    out = {
        "dataset": t.dataset, "metric": t.metric, "by": t.by, "caption": t.caption, "notes": t.notes,
        "columns": t.columns,
        "estimators": {c: {"lookahead": t.lookahead_text(c), "gains": t.tuning_text(c),
                           **{k: _json_param(k, v) for k, v in t.column_info.get(c, {}).items() if k != "fs_values"}}
                       for c in t.columns},
        "rows": [{t.by: r, "trials": [t.trials[k] for k in t.members[i]],
                  "cells": {c: {"value": None if t.status[i, j] != "ok" else float(t.values[i, j]),
                                "status": str(t.status[i, j]), "seen_in_training": bool(t.seen[i, j])}
                            for j, c in enumerate(t.columns)}}
                 for i, r in enumerate(t.rows)],
        "average": {c: (None if math.isnan(a) else float(a)) for c, a in zip(t.columns, t.averages(), strict=True)},
    }
    if t.trial_seen.any():
        out["average_unseen"] = {c: (None if math.isnan(a) else float(a))
                                 for c, a in zip(t.columns, t.averages(exclude_seen=True), strict=True)}
    if summary is not None:
        out["summary"] = json.loads(summary.to_json(orient="index"))
    return out


def _json_param(key: str, value):
    if key == "params" and isinstance(value, str):
        try:
            return json.loads(value)
        except ValueError:
            return value
    return value


def rich_tables(tables: list[ErrorTable]):
    """rich ``Table`` objects: best value per row in bold green, look-ahead and gains under the
    column names, the notes as caption."""
    from rich.markup import escape
    from rich.table import Table

    out = []
    for t in tables:
        keys = t.tuning_keys()
        rt = Table(title=escape(t.caption), caption=escape("\n".join(t.notes)), caption_justify="left",
                   show_lines=False)
        rt.add_column(t.row_header, style="bold")
        for c in t.columns:
            rt.add_column(escape(c), justify="right")
        rt.add_row("[dim]look-ahead[/]", *(f"[dim]{t.lookahead_text(c)}[/]" for c in t.columns))
        rt.add_row("[dim]gains[/]", *(f"[dim]({keys[t.tuning_text(c)]})[/]" for c in t.columns), end_section=True)
        body, foot = marked_rows(t, "terminal")
        for name, row in zip(t.rows, body, strict=True):
            rt.add_row(escape(name), *row)
        rt.add_section()
        for label, cells in foot:
            rt.add_row(label, *cells, style="italic")
        out.append(rt)
    return out
