"""The runner: results files, executors agree bit for bit, cache, failure isolation."""
import json

import numpy as np
import pandas as pd
import pytest

import imubench
from imubench.core.metrics import METRICS
from imubench.estimators.base import _REGISTRY, Estimator, EstimatorTags, register_estimator
from imubench.runner.plan import parse_set_options, plan_jobs

FAST = "static_tilted_100hz,slow_rotation_50hz,fast_rotation_200hz"


@pytest.fixture
def broken_estimators():
    """Estimators that raise, return NaN, or return non-unit quaternions (removed afterwards)."""

    class Raises(Estimator):
        tags = EstimatorTags(family="baseline")

        def __init__(self):
            pass

        def _estimate(self, s):
            raise RuntimeError("boom")

    class NaNs(Raises):
        def _estimate(self, s):
            q = np.tile([1.0, 0, 0, 0], (s.n, 1))
            q[5] = np.nan
            return q

    class NonUnit(Raises):
        def _estimate(self, s):
            return np.tile([2.0, 0, 0, 0], (s.n, 1))

    names = {"t-raises": Raises, "t-nans": NaNs, "t-nonunit": NonUnit}
    for n, c in names.items():
        register_estimator(n)(c)
    yield list(names)
    for n in names:
        _REGISTRY.pop(n, None)


def test_run_writes_results_and_manifest(tmp_path):
    df = imubench.run(estimators=["madgwick", "gyro"], datasets=["synthetic"], trials=FAST,
                      executor="serial", out=tmp_path / "r", params={"madgwick": {"beta": 0.05}})
    assert isinstance(df, pd.DataFrame) and len(df) == 6
    assert set(METRICS) <= set(df.columns) and (df["status"] == "ok").all()
    assert df.loc[df.estimator_name == "madgwick", "estimator"].iloc[0] == "madgwick(beta=0.05)"
    run_dir = tmp_path / "r"
    assert df.attrs["run_dir"] == str(run_dir)
    on_disk = pd.read_csv(run_dir / "metrics.csv")
    np.testing.assert_allclose(on_disk["inclination"], df["inclination"])
    assert len(pd.read_parquet(run_dir / "metrics.parquet")) == 6
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["status"] == "complete" and man["n_jobs"] == 6
    assert man["estimators"]["madgwick(beta=0.05)"]["params"]["beta"] == 0.05
    assert man["environment"]["packages"]["numpy"] and man["environment"]["imubench"] == imubench.__version__
    assert set(man["trials"]) == {f"synthetic/{t}" for t in FAST.split(",")}
    assert man["command"]


def test_serial_process_and_dask_give_identical_metrics(tmp_path):
    kw = dict(estimators="madgwick,gyro,acc", datasets="synthetic", trials=FAST, cache=False)
    a = imubench.run(executor="serial", out=tmp_path / "a", **kw)
    b = imubench.run(executor="process", jobs=2, out=tmp_path / "b", **kw)
    c = imubench.run(executor="dask", jobs=2, out=tmp_path / "c", **kw)
    cols = list(METRICS) + ["heading_offset_deg", "n_eval"]
    for other in (b, c):
        assert other[["dataset", "trial", "estimator"]].equals(a[["dataset", "trial", "estimator"]])
        np.testing.assert_array_equal(other[cols].to_numpy(), a[cols].to_numpy())


def test_cache_second_run_computes_nothing_and_param_change_recomputes_only_it(tmp_path):
    cache = tmp_path / "cache"
    kw = dict(datasets="synthetic", trials=FAST, executor="serial", cache_dir=cache)
    first = imubench.run(estimators="madgwick,gyro", out=tmp_path / "1", **kw)
    assert not first["cached"].any()
    second = imubench.run(estimators="madgwick,gyro", out=tmp_path / "2", **kw)
    assert second["cached"].all()
    np.testing.assert_array_equal(first["inclination"], second["inclination"])
    third = imubench.run(estimators="madgwick,gyro", params={"madgwick": {"beta": 0.2}}, out=tmp_path / "3", **kw)
    assert third.loc[third.estimator_name == "gyro", "cached"].all()
    assert not third.loc[third.estimator_name == "madgwick", "cached"].any()


def test_the_manifest_says_where_the_wall_time_went(tmp_path):
    """phases_s: planning, the first result, computing and writing, in seconds, that add up to
    wall_s; a run whose every job is cached has no computing phase; read_manifest accepts it."""
    from imubench.runner.rundir import read_manifest
    kw = dict(estimators="madgwick,gyro", datasets="synthetic", trials=FAST, executor="process", jobs=2,
              cache_dir=tmp_path / "cache")
    imubench.run(out=tmp_path / "cold", **kw)
    imubench.run(out=tmp_path / "warm", **kw)
    cold, warm = (read_manifest(tmp_path / d) for d in ("cold", "warm"))
    ph = cold["phases_s"]
    assert list(ph) == ["planning", "first_result", "computing", "writing"]
    assert all(v >= 0 for v in ph.values()) and ph["first_result"] <= ph["computing"]
    assert ph["planning"] + ph["computing"] + ph["writing"] == pytest.approx(cold["wall_s"], abs=0.01)
    assert list(warm["phases_s"]) == ["planning", "writing"]
    assert warm["phases_s"]["planning"] + warm["phases_s"]["writing"] == pytest.approx(warm["wall_s"], abs=0.01)


def test_failures_are_isolated(tmp_path, broken_estimators):
    df = imubench.run(estimators=broken_estimators + ["madgwick"], datasets="synthetic", trials="static_tilted_100hz",
                      executor="serial", out=tmp_path / "f")
    status = dict(zip(df["estimator"], df["status"], strict=True))
    assert status == {"t-raises": "failed", "t-nans": "failed", "t-nonunit": "failed", "madgwick": "ok"}
    err = dict(zip(df["estimator"], df["error"], strict=True))
    assert "boom" in err["t-raises"] and "non-finite" in err["t-nans"] and "unit-norm" in err["t-nonunit"]
    assert df.loc[df.status == "failed", "inclination"].isna().all()


def test_timeout_marks_the_job_failed(tmp_path):
    class Slow(Estimator):
        def __init__(self):
            pass

        def _estimate(self, s):
            import time
            time.sleep(2.0)
            return np.tile([1.0, 0, 0, 0], (s.n, 1))

    register_estimator("t-slow")(Slow)
    try:
        df = imubench.run(estimators="t-slow", datasets="synthetic", trials="static_tilted_100hz", executor="serial",
                          timeout=0.2, out=tmp_path / "t", cache=False)
    finally:
        _REGISTRY.pop("t-slow", None)
    assert df["status"].iloc[0] == "failed" and "timeout" in df["error"].iloc[0]


def test_unknown_names_and_params_fail_before_running():
    with pytest.raises(KeyError, match="Valid estimators: .*madgwick"):
        plan_jobs(["nope"], ["synthetic"])
    with pytest.raises(KeyError, match="Valid datasets: .*synthetic"):
        plan_jobs(["madgwick"], ["nope"])
    with pytest.raises(ValueError, match="no parameter 'gamma'"):
        plan_jobs(["madgwick"], ["synthetic"], params={"madgwick": {"gamma": 1}})
    with pytest.raises(ValueError, match="not in the run"):
        plan_jobs(["madgwick"], ["synthetic"], params={"gyro": {"init_samples": 2}})


def test_set_option_parsing():
    assert parse_set_options(["Madgwick.beta=0.03", "madgwick9d.legacy_c=true", "x.name=abc"]) == {
        "madgwick": {"beta": 0.03}, "madgwick9d": {"legacy_c": True}, "x": {"name": "abc"}}
    with pytest.raises(ValueError, match="ESTIMATOR.PARAM=VALUE"):
        parse_set_options(["beta=0.1"])


def test_names_are_case_insensitive():
    assert imubench.get_estimator("MadGwick").name == "madgwick"
