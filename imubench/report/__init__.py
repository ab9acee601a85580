"""Reports built from a run directory alone: tables (paper shape), statistics, run comparisons,
regression baselines, figures and a self-contained HTML report.

Every name is imported on first use (PEP 562), so a command that only prints a terminal table
(``imubench tune``: :mod:`imubench.report.terminal`) pays for neither pandas (tables) nor
matplotlib (figures).
"""
from __future__ import annotations

import importlib

#: public name -> the submodule that defines it
_WHERE = {
    "FORMATS": "formats", "render": "formats", "rich_tables": "formats",
    "BY": "tables", "ErrorTable": "tables", "build_tables": "tables", "trial_groups": "tables",
    "boxplot": "plots", "colour_map": "plots", "estimator_colour": "plots", "timeseries_plot": "plots",
    "write_boxplots": "plots",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{where}", __name__), name)
    globals()[name] = value             # found directly next time
    return value
