"""One bad estimator fails its own rows only: a corrupt checkpoint, a worker-killing estimator,
a cache that cannot be written; a table whose first row has no result still prints (exit 3)."""
from __future__ import annotations

import pandas as pd
import pytest
from click.testing import CliRunner

import imubench
from imubench.cli import main
from imubench.runner import execute, executors, store
from imubench.runner.api import RunNotice
from imubench.runner.rundir import read_metrics, write_metrics

TRIALS = "static_tilted_100hz,combined_100hz"

def test_corrupt_checkpoint_fails_only_its_rows(tmp_path):
    bad = tmp_path / "CORRUPT.pt"
    bad.write_bytes(b"not a checkpoint at all")
    df = imubench.run(estimators="modela,madgwick", datasets="synthetic", trials=TRIALS, executor="serial",
                      params={"modela": {"weights": str(bad)}}, out=tmp_path / "r", cache=False)
    mine = df[df["estimator_name"] == "modela"]
    other = df[df["estimator_name"] == "madgwick"]
    assert len(mine) == 2 and (mine["status"] == "failed").all()
    assert mine["error"].str.startswith("CheckpointError:").all()
    assert not mine["error"].str.contains("worker lost").any()
    assert len(other) == 2 and (other["status"] == "ok").all() and other["inclination"].notna().all()


def test_worker_crash_is_traced_to_its_job(tmp_path, crash_estimator):
    crash_estimator("t-crash2", "imubench_crashplugin2")
    df = imubench.run(estimators="t-crash2,gyro", datasets="synthetic", trials=TRIALS, executor="process",
                      jobs=2, out=tmp_path / "r", cache=False)
    status = {(r.estimator, r.trial): r.status for r in df.itertuples()}
    assert status == {("t-crash2", "static_tilted_100hz"): "ok", ("gyro", "static_tilted_100hz"): "ok",
                      ("t-crash2", "combined_100hz"): "failed", ("gyro", "combined_100hz"): "ok"}
    err = df.loc[df.estimator == "t-crash2", "error"].dropna()
    err = err[err != ""].iloc[0]
    assert err.startswith("worker lost while running t-crash2 on synthetic/combined_100hz (BrokenProcessPool")


def test_task_error_is_not_a_lost_worker():
    class Raising:
        def result(self):
            raise RuntimeError("boom")

    job = imubench.runner.plan.plan_jobs(["gyro"], ["synthetic"], "static_tilted_100hz")[0]
    (row,) = executors._rows_or_failure(Raising(), [job])
    assert row["status"] == "failed" and row["error"] == "error in the worker: RuntimeError: boom"


def test_cache_write_error_never_fails_a_computed_job(tmp_path, monkeypatch, capsys):
    """The cache write's own guard (``ResultCache.put`` returns the reason, never raises) is the
    only one: a full disk under it still fails no job."""
    def full_disk(path, text, durable=True):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(store, "atomic_write_text", full_disk)
    with pytest.warns(RunNotice) as notes:
        df = imubench.run(estimators="gyro,acc", datasets="synthetic", trials=TRIALS, executor="serial",
                          out=tmp_path / "r", cache_dir=tmp_path / "cache")
    assert (df["status"] == "ok").all() and len(df) == 4
    said = [str(n.message) for n in notes if "result cache cannot be written" in str(n.message)]
    assert len(said) == 1 and "No space left on device" in said[0]


def _first_row_without_result(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with gyro's first trial replaced by a row of a job that never ran (no tags)."""
    first = df.index[df["estimator"] == "gyro"][0]
    job = imubench.runner.plan.plan_jobs(["gyro"], ["synthetic"], df.loc[first, "trial"])[0]
    lost = pd.DataFrame([execute.failed_row(job, "loading trial: OSError: gone")])
    return pd.concat([df.drop(index=first).iloc[:0], lost, df.drop(index=first)], ignore_index=True)


def test_run_prints_the_table_when_a_first_trial_has_no_result(tmp_path, monkeypatch):
    real = execute.load_trial

    def flaky(ref):
        if ref.name == "static_tilted_100hz":
            raise OSError("gone")
        return real(ref)

    monkeypatch.setattr(execute, "load_trial", flaky)
    res = CliRunner().invoke(main, ["run", "-e", "gyro,acc", "-d", "synthetic", "-t", TRIALS, "--executor", "serial",
                                    "--no-cache", "--out", str(tmp_path / "r")])
    assert res.exit_code == 3, res.output
    assert "combined_100hz" in res.output and "failed" in res.output
    assert "loading trial: OSError: gone" in " ".join(res.output.split())


def test_report_prints_the_table_when_a_first_trial_has_no_result(tmp_path):
    df = imubench.run(estimators="gyro,acc", datasets="synthetic", trials=TRIALS, executor="serial",
                      out=tmp_path / "r", cache=False)
    run_dir = tmp_path / "r"
    write_metrics(run_dir, _first_row_without_result(read_metrics(run_dir)))
    res = CliRunner().invoke(main, ["report", str(run_dir), "--no-plots"])
    assert res.exit_code == 3, res.output
    assert "combined_100hz" in res.output and "1 of 4 jobs" in res.output
    assert len(df) == 4


def test_dask_killed_worker_is_traced_to_its_job(tmp_path, crash_estimator):
    import dask
    import distributed  # noqa: F401 - its config defaults are loaded before dask.config.set below

    crash_estimator("t-crash3", "imubench_crashplugin3")
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        df = imubench.run(estimators="t-crash3,gyro", datasets="synthetic", trials=TRIALS, executor="dask",
                          jobs=1, out=tmp_path / "r", cache=False)
    status = {(r.estimator, r.trial): r.status for r in df.itertuples()}
    assert status == {("t-crash3", "static_tilted_100hz"): "ok", ("gyro", "static_tilted_100hz"): "ok",
                      ("t-crash3", "combined_100hz"): "failed", ("gyro", "combined_100hz"): "ok"}
    err = df.loc[(df.estimator == "t-crash3") & (df.trial == "combined_100hz"), "error"].iloc[0]
    assert err.startswith("worker lost while running t-crash3 on synthetic/combined_100hz (KilledWorker"), err
