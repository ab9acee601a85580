"""Reports built from a run directory alone: tables (paper shape), statistics, run comparisons,
regression baselines, figures and a self-contained HTML report.

Everything is imported lazily: figures (``imubench.report.boxplot`` loads matplotlib on first
use), so table-only users — and ``imubench run`` until it plots — do not pay for matplotlib; and
the tables (pandas and the runner), so that ``imubench.report.terminal`` alone (what
``imubench tune`` prints with) costs only rich.
"""
from importlib import import_module

_PLOTS = ("boxplot", "colour_map", "estimator_colour", "timeseries_plot", "write_boxplots")
_LAZY = {"FORMATS": "render", "render": "render", "rich_tables": "render", "BY": "tables", "ErrorTable": "tables",
         "build_tables": "tables", "trial_groups": "tables", **{name: "plots" for name in _PLOTS}}

__all__ = ["BY", "FORMATS", "ErrorTable", "boxplot", "build_tables", "colour_map", "estimator_colour", "render",
           "rich_tables", "timeseries_plot", "trial_groups", "write_boxplots"]


def __getattr__(name):
    if name in _LAZY:
        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
