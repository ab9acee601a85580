"""Fixtures of the runner tests: estimators from a throw-away plugin distribution, importable by
spawned pool workers and Dask workers as well as by this process."""
import pytest

from imubench.estimators.base import _REGISTRY, register_estimator

CRASH_PLUGIN = '''
import os
import numpy as np
from imubench.estimators import Estimator, EstimatorTags

class Crash(Estimator):
    """Kills its worker process on the combined_100hz trial (a native abort stand-in)."""
    tags = EstimatorTags(family="baseline")
    param_help = {}
    param_spec = {}
    tuning = "none"
    def __init__(self):
        pass
    def estimate(self, trial):  # the trial by its name (which _estimate's sensors do not carry)
        if trial.name == "combined_100hz":
            os._exit(13)
        return super().estimate(trial)

    def _estimate(self, s):
        return np.tile([1.0, 0, 0, 0], (s.n, 1))
'''


@pytest.fixture
def worker_estimator(make_plugin, monkeypatch):
    """``install(name, module, source, cls)``: estimator ``name`` = class ``cls`` of plugin module
    ``module`` (written from ``source``), registered here and on the workers' PYTHONPATH; returns
    the workers' environment. Unregistered at teardown."""
    names = []

    def install(name: str, module: str, source: str, cls: str) -> dict[str, str]:
        env = make_plugin(module, source, {"imubench.estimators": {name: f"{module}:{cls}"}})
        monkeypatch.setenv("PYTHONPATH", env["PYTHONPATH"])
        monkeypatch.syspath_prepend(str(make_plugin.site))
        register_estimator(name, f"{module}:{cls}")
        names.append(name)
        return env

    yield install
    for name in names:
        _REGISTRY.pop(name, None)


@pytest.fixture
def crash_estimator(worker_estimator):
    """``crash_estimator(name, module)``: :data:`CRASH_PLUGIN`'s ``Crash`` installed as ``name``."""
    return lambda name, module: worker_estimator(name, module, CRASH_PLUGIN, "Crash")
