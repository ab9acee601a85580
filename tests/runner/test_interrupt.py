"""SIGTERM / SIGINT to a real `imubench run`: the workers stop, the manifest says interrupted,
finished rows stay, the resume command is printed, and resuming gives the uninterrupted numbers.
Dask: no workers (a message, then --timeout), a killed scheduler (kept rows, resumable), paths
resolved on the client and checked on the workers."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import imubench
from imubench.core.errors import UsageError
from imubench.core.metrics import METRICS
from imubench.runner import executors
from imubench.runner.api import RunInterrupted
from imubench.runner.plan import plan_jobs
from imubench.runner.rundir import read_manifest, read_metrics

TRIALS = ("static_tilted_100hz,slow_rotation_50hz,slow_rotation_100hz,fast_rotation_200hz,combined_100hz,"
          "slow_translation_100hz")

SLOW_PLUGIN = '''
import os
import time
from imubench.core.quat import tilt_from_acc
from imubench.estimators import Estimator, EstimatorTags

class Slow(Estimator):
    """Accelerometer tilt, after IMUBENCH_TEST_SLOW seconds of sleep (0 when unset)."""
    tags = EstimatorTags(family="baseline")
    param_help = {}
    param_spec = {}
    tuning = "none"
    def __init__(self):
        pass
    def _estimate(self, s):
        time.sleep(float(os.environ.get("IMUBENCH_TEST_SLOW", "0")))
        return tilt_from_acc(s.acc)
'''
COLS = list(METRICS) + ["n_eval"]
IMUBENCH = str(Path(sys.executable).with_name("imubench"))


@pytest.fixture
def slow_plugin(worker_estimator):
    return worker_estimator("t-slow", "imubench_slowplugin", SLOW_PLUGIN, "Slow")


def _children(pid: int) -> list[int]:
    """PIDs of the live descendants of ``pid`` (from /proc)."""
    parent = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(stat.parent.name)] = int(fields[1])
    out, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out.extend(kids)
        frontier.extend(kids)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for(predicate, bound_s: float = 120.0, step_s: float = 0.2) -> bool:
    end = time.monotonic() + bound_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step_s)
    return predicate()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads worker PIDs from /proc")
@pytest.mark.parametrize("signum, executor", [(signal.SIGTERM, "process"), (signal.SIGINT, "process"),
                                              (signal.SIGTERM, "dask")])
def test_signal_stops_workers_marks_interrupted_and_resumes_identically(tmp_path, slow_plugin, signum, executor):
    run_dir, log = tmp_path / "run", tmp_path / "run.jsonl"
    env = dict(slow_plugin, IMUBENCH_TEST_SLOW="1.5")
    cmd = [IMUBENCH, "run", "-e", "t-slow,gyro", "-d", "synthetic", "-t", TRIALS,
           "--executor", executor, "-j", "2", "--no-cache", "-q", "--out", str(run_dir), "--log", str(log)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(lambda: log.exists() and len(log.read_text().splitlines()) >= 2), "no job finished"
        workers = _children(proc.pid)
        assert workers, "no worker processes"
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum, err[-3000:]
    assert _wait_for(lambda: not any(_alive(p) for p in workers), bound_s=5.0), "workers still running"
    text = " ".join(err.split())
    assert f"resume with: imubench run --resume {run_dir}" in text
    manifest = read_manifest(run_dir)
    assert manifest["status"] == "interrupted" and manifest["interrupted_by"] == signal.Signals(signum).name
    kept = read_metrics(run_dir)
    assert 2 <= len(kept) < 12 and (kept["status"] == "ok").all()
    assert manifest["jobs_done"] == len(kept)

    res = subprocess.run([IMUBENCH, "run", "--resume", str(run_dir), "-q",
                          "--executor", "serial"], env=slow_plugin, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    resumed = read_metrics(run_dir)
    assert read_manifest(run_dir)["status"] == "complete"
    assert resumed["cached"].sum() >= len(kept)
    reference = imubench.run(estimators="t-slow,gyro", datasets="synthetic", trials=TRIALS, executor="serial",
                             cache=False, out=tmp_path / "ref")
    assert list(resumed["job_id"]) == list(reference["job_id"])
    np.testing.assert_array_equal(resumed[COLS].to_numpy(), reference[COLS].to_numpy())


def test_dask_without_workers_says_so_and_honours_timeout(tmp_path, capfd):
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, protocol="tcp://", host="127.0.0.1",
                      dashboard_address=None) as cluster:
        with pytest.raises(RunInterrupted) as info:
            imubench.run(estimators="gyro", datasets="synthetic", trials="static_tilted_100hz", executor="dask",
                         scheduler=cluster.scheduler_address, timeout=2, out=tmp_path / "r", cache=False)
    assert "no Dask worker connected for 2 s (--timeout)" in info.value.reason
    assert "waiting for workers (0 connected) since" in capfd.readouterr().err
    assert read_manifest(tmp_path / "r")["status"] == "interrupted"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_dask_scheduler_lost_keeps_rows_and_resumes(tmp_path, slow_plugin):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(slow_plugin, IMUBENCH_TEST_SLOW="1.0")
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", str(port), "--dashboard-address", ":0"], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                               "--nworkers", "1", "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rows = []

    def log(row):
        rows.append(row)
        if len(rows) == 2:
            sched.kill()

    try:
        from dask.distributed import Client

        with Client(address, timeout=120) as c:
            c.wait_for_workers(1, timeout=120)
        with pytest.raises(RunInterrupted) as info:
            imubench.run(estimators="t-slow,gyro", datasets="synthetic", trials=TRIALS, executor="dask",
                         scheduler=address, out=tmp_path / "r", cache=False, log=log)
    finally:
        for p in (sched, worker):
            p.kill()
            p.wait(timeout=30)
    assert info.value.reason.startswith("scheduler lost"), info.value.reason
    manifest = read_manifest(tmp_path / "r")
    assert manifest["status"] == "interrupted"
    kept = read_metrics(tmp_path / "r")
    assert len(kept) >= 2 and (kept["status"] == "ok").all()  # nothing marked failed, no NaN crash
    done = imubench.run([], [], resume=tmp_path / "r", executor="serial")
    assert (done["status"] == "ok").all() and done["cached"].sum() >= len(kept)
    assert read_manifest(tmp_path / "r")["config"]["executor"] == "serial"  # finished elsewhere, recorded


def test_relative_paths_are_resolved_on_the_client(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    df = imubench.run(estimators="gyro", datasets="synthetic", trials="static_tilted_100hz", executor="serial",
                      out="rel/run", data_root="data", cache=False, save_estimates=True)
    run_dir = Path(df.attrs["run_dir"])
    assert run_dir.is_absolute() and run_dir == tmp_path / "rel" / "run"
    config = read_manifest(run_dir)["config"]
    assert config["data_root"] == str(tmp_path / "data")
    assert list((run_dir / "estimates").rglob("*.npz"))


def test_dask_refuses_paths_the_workers_cannot_use(tmp_path):
    from dask.distributed import LocalCluster

    jobs = plan_jobs(["gyro"], ["synthetic"], "static_tilted_100hz")
    job = jobs[0]
    moved = type(job)(job.estimator, type(job.trial)(job.trial.dataset, job.trial.name, str(tmp_path / "nowhere")))
    with LocalCluster(n_workers=1, processes=False, protocol="tcp://", host="127.0.0.1",
                      dashboard_address=None) as cluster:
        with pytest.raises(UsageError, match=r"cannot use the run's paths: .*nowhere: does not exist on the worker"):
            list(executors.execute("dask", [[moved]], {"cache_dir": str(tmp_path / "c")},
                                   scheduler=cluster.scheduler_address))
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            if not os.access(ro, os.W_OK):  # root may write anywhere: then nothing to refuse
                with pytest.raises(UsageError, match=r"ro/cache: not writable by the worker"):
                    list(executors.execute("dask", [[job]], {"cache_dir": str(ro / "cache")},
                                   scheduler=cluster.scheduler_address))
        finally:
            ro.chmod(0o700)


def test_manifest_is_json_after_interrupt(tmp_path):
    """The interrupted manifest is complete JSON with the counts (read back by --resume)."""
    with pytest.raises(RunInterrupted):
        def stop(row):
            raise KeyboardInterrupt
        imubench.run(estimators="gyro", datasets="synthetic", trials="static_tilted_100hz,combined_100hz",
                     executor="serial", out=tmp_path / "r", cache=False, log=stop)
    m = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert m["status"] == "interrupted" and m["interrupted_by"] == "SIGINT" and m["jobs_done"] == 1
