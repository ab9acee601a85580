"""Running benchmarks: plan jobs, execute them (serial, process pool, Dask), store results.

The API (:mod:`.api`, which imports pandas) loads on first use of one of its names, so commands
that only plan (``imubench tune`` parsing ``--dataset-option``) do not pay for it.
"""
from __future__ import annotations

__all__ = ["RunConfig", "load_params_file", "run", "run_config"]


def __getattr__(name: str):
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from . import api
    value = getattr(api, name)
    globals()[name] = value             # found directly next time
    return value
