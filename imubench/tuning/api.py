"""``tune()``: load the trials of some datasets and grid-search an estimator on them (the CLI's backend)."""
from __future__ import annotations

import datetime as _dt
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from .. import __version__
from ..core.errors import UsageError
from ..datasets import load_dataset
from ..datasets.base import parse_dataset_spec
from ..estimators.base import estimator_class
from .grid import parse_grid
from .search import TuneResult, grid_search

__all__ = ["tune", "provenance"]


def tune(estimator: str, datasets: Sequence[str], grid: Sequence[str] | Mapping[str, Sequence[Any]],
         metric: str | None = None, fixed: Mapping[str, Any] | None = None, data_root: str | None = None,
         trials: str | None = None, progress: Callable[[int, int, str], None] | None = None,
         dataset_options: Mapping[str, Mapping[str, Any]] | None = None) -> TuneResult:
    """Grid-search ``estimator`` on every trial of ``datasets`` (specs like ``broad`` or
    ``broad:test``; ``trials`` a glob). ``grid``: ``--grid`` strings or axes {name: values}.
    ``dataset_options``: adapter options by dataset name (``--dataset-option``).
    Trials without a magnetometer are left out for a 9D estimator (recorded in ``meta``)."""
    axes = parse_grid(grid) if not isinstance(grid, Mapping) else {k: list(v) for k, v in grid.items()}
    cls = estimator_class(estimator)
    loaded, skipped = [], []
    options = dict(dataset_options or {})
    stray = sorted(set(options) - {parse_dataset_spec(d)[0] for d in datasets})
    if stray:
        raise UsageError(f"dataset options given for dataset(s) not tuned on: {', '.join(stray)}")
    for spec in datasets:
        for tr in load_dataset(spec, data_root=data_root, trials=trials,
                               options=options.get(parse_dataset_spec(spec)[0])):
            (skipped if cls.tags.uses_mag and tr.mag is None else loaded).append(tr)
    if not loaded:
        why = f" ({len(skipped)} trials without magnetometer left out)" if skipped else ""
        raise UsageError(f"no trials in {', '.join(datasets)} to tune '{estimator}' on{why}")
    res = grid_search(estimator, loaded, axes, metric=metric, fixed=fixed, progress=progress)
    res.meta.update({
        "datasets": list(datasets), "dataset_options": options, "trial_glob": trials,
        "skipped_no_mag": [t.key for t in skipped],
        "grid_spec": list(grid) if not isinstance(grid, Mapping) else None,
        "imubench": __version__, "date": _dt.datetime.now().isoformat(timespec="seconds"),
    })
    return res


def provenance(res: TuneResult) -> dict[str, Any]:
    """How a saved setting was found (goes into the parameter file)."""
    idx = res.choice("tagp")[0]
    loto = res.table("loto")[-1][res.metric]
    return {
        "strategy": "tagp", "metric": res.metric, "mean_deg": float(res.mean_over_trials()[idx]),
        "loto_mean_deg": loto, "datasets": res.meta.get("datasets"), "n_trials": len(res.trials),
        "grid": res.meta.get("grid_spec") or res.axes, "fixed": res.fixed,
        "imubench": res.meta.get("imubench"), "date": res.meta.get("date"),
    }
