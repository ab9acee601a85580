"""Executors: an external Dask scheduler gives the same numbers; a crashing worker fails only its jobs."""

import numpy as np

import imubench
from imubench.core.metrics import METRICS

TRIALS = "static_tilted_100hz,slow_rotation_50hz,fast_rotation_200hz,combined_100hz"

def test_external_dask_scheduler_matches_serial(tmp_path):
    from dask.distributed import LocalCluster

    kw = dict(estimators="madgwick,gyro", datasets="synthetic", trials=TRIALS, cache=False)
    serial = imubench.run(executor="serial", out=tmp_path / "s", **kw)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dask = imubench.run(executor="dask", scheduler=cluster.scheduler_address, out=tmp_path / "d", **kw)
    cols = list(METRICS) + ["n_eval"]
    np.testing.assert_array_equal(serial[cols].to_numpy(), dask[cols].to_numpy())


def test_crashed_worker_fails_only_its_trial(tmp_path, crash_estimator):
    crash_estimator("t-crash", "imubench_crashplugin")
    df = imubench.run(estimators="t-crash", datasets="synthetic", trials=TRIALS, executor="process", jobs=2,
                      out=tmp_path / "r", cache=False)
    by_trial = dict(zip(df["trial"], df["status"], strict=True))
    assert by_trial["combined_100hz"] == "failed"
    assert "worker lost" in df.loc[df.trial == "combined_100hz", "error"].iloc[0]
    assert len(df) == 4 and (df["status"] == "ok").sum() == 3  # the others were retried in a fresh pool


def test_executors_agree_on_real_broad_trials(tmp_path, shared_data):
    kw = dict(estimators="madgwick,gyro", datasets="broad", trials="02_*,07_*,31_*", data_root=shared_data,
              cache=False)
    runs = [imubench.run(executor=e, jobs=2, out=tmp_path / e, **kw) for e in ("serial", "process", "dask")]
    assert len(runs[0]) == 6 and (runs[0]["status"] == "ok").all()
    cols = list(METRICS) + ["n_eval"]
    for other in runs[1:]:
        np.testing.assert_array_equal(runs[0][cols].to_numpy(), other[cols].to_numpy())


def test_jsonl_log_has_one_line_per_job(tmp_path):
    import json

    from click.testing import CliRunner

    from imubench.cli import main

    log = tmp_path / "run.jsonl"
    res = CliRunner().invoke(main, ["run", "-e", "gyro,acc", "-d", "synthetic", "-t", TRIALS, "-q", "--executor",
                                    "serial", "--out", str(tmp_path / "r"), "--log", str(log)])
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert len(lines) == 8 and {x["estimator"] for x in lines} == {"gyro", "acc"}
    assert all(x["status"] == "ok" and x["inclination"] >= 0 for x in lines)
