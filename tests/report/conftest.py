"""A small real run shared by the report tests (synthetic trials, estimates saved)."""
from __future__ import annotations

import pandas as pd
import pytest

import imubench
from imubench.runner.rundir import write_metrics

TRIALS = "static_tilted_100hz,slow_rotation_100hz,fast_rotation_200hz,combined_100hz,rotation_with_breaks_100hz"
ESTIMATORS = "gyro,acc,madgwick,madgwick9d"


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory):
    """A finished run: 4 estimators (one 9D) x 5 synthetic trials, with saved estimates."""
    out = tmp_path_factory.mktemp("report-run") / "run"
    imubench.run(estimators=ESTIMATORS, datasets="synthetic", trials=TRIALS, executor="serial", out=out,
                 save_estimates=True, cache=False)
    return out


@pytest.fixture(scope="session")
def metrics(run_dir):
    return pd.read_csv(run_dir / "metrics.csv")


@pytest.fixture
def leaky_run(run_dir, metrics, tmp_path):
    """A copy of the run where madgwick 'saw' two trials in training (as a learned model would)."""
    df = metrics.copy()
    seen = (df["estimator"] == "madgwick") & df["trial"].isin(["static_tilted_100hz", "combined_100hz"])
    df["seen_in_training"] = seen
    out = tmp_path / "leaky"
    out.mkdir()
    write_metrics(out, df)
    (out / "manifest.json").write_text((run_dir / "manifest.json").read_text())
    return out, df
