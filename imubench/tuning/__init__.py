"""Tuning estimator parameters over trials: grids, the four selection strategies, parameter files.

Python API::

    from imubench.tuning import grid_search, parse_grid
    res = grid_search("madgwick9d", trials, parse_grid(["beta=0.01:0.30:30"]), fixed={"legacy_c": True})
    res.table("loto"); res.best_params()

``load_params(path)`` reads the files that ``imubench tune --save`` writes (for ``imubench run
--params FILE``); the format is described in :mod:`imubench.tuning.params`.
"""
from .grid import expand, parse_axis, parse_grid, parse_value
from .params import FORMAT, load_params, save_params, saved_labels, validate_params
from .search import STRATEGIES, STRATEGY_TITLES, TuneResult, default_metric, grid_search, reported_metrics

__all__ = ["FORMAT", "STRATEGIES", "STRATEGY_TITLES", "TuneResult", "default_metric", "expand", "grid_search",
           "load_params", "parse_axis", "parse_grid", "parse_value", "reported_metrics", "save_params",
           "saved_labels", "validate_params"]
