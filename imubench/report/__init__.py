"""Reports built from a run directory alone: tables (paper shape), statistics, run comparisons,
regression baselines, figures and a self-contained HTML report.

Figures are imported lazily (``imubench.report.boxplot`` loads matplotlib on first use), so
table-only users — and ``imubench run`` until it plots — do not pay for matplotlib.
"""
from .render import FORMATS, render, rich_tables
from .tables import BY, ErrorTable, build_tables, trial_groups

_PLOTS = ("boxplot", "colour_map", "estimator_colour", "timeseries_plot", "write_boxplots")

__all__ = ["BY", "FORMATS", "ErrorTable", "boxplot", "build_tables", "colour_map", "estimator_colour", "render",
           "rich_tables", "timeseries_plot", "trial_groups", "write_boxplots"]


def __getattr__(name):
    if name in _PLOTS:
        from . import plots
        return getattr(plots, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
