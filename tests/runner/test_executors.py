"""Executors: an external Dask scheduler gives the same numbers; a crashing worker fails only its jobs."""

import os
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import imubench
from imubench.core.errors import UsageError
from imubench.core.metrics import METRICS
from imubench.runner import executors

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


@pytest.fixture
def no_server_yet(monkeypatch):
    """This module's pool_context as in a process that started no fork server (an earlier test's
    pool may run one: it is not taken for somebody else's)."""
    monkeypatch.setattr(executors, "_SERVER_STATE", [])
    monkeypatch.setattr(executors, "_foreign_server", lambda: False)


_LOADED = ("sorted(m for m in ('imubench.runner.execute', 'imubench.runner.warm', 'numba', 'numba.np.arraymath') "
           "if m in __import__('sys').modules)")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is used on Linux only")
def test_pool_workers_fork_from_a_server_that_loaded_the_job_modules_and_numba(no_server_yet):
    """A worker starts with the job modules imported and numba's compiler initialised
    (numba.np.arraymath is loaded by that initialisation), before its first task."""
    ctx = executors.pool_context()
    assert ctx.get_start_method() == "forkserver"
    with ProcessPoolExecutor(1, mp_context=ctx) as pool:
        assert pool.submit(eval, _LOADED).result() == [
            "imubench.runner.execute", "imubench.runner.warm", "numba", "numba.np.arraymath"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is used on Linux only")
def test_a_pool_made_after_the_environment_or_directory_changed_spawns_workers_that_see_it(monkeypatch, tmp_path,
                                                                                           no_server_yet):
    """Forked workers would carry the fork server's environment and working directory: once
    either differs from the server's, workers are spawned and see the current ones."""
    assert executors.pool_context().get_start_method() == "forkserver"
    monkeypatch.setenv("IMUBENCH_TEST_POOL_MARK", "changed")
    ctx = executors.pool_context()
    assert ctx.get_start_method() == "spawn"
    with ProcessPoolExecutor(1, mp_context=ctx) as pool:
        assert pool.submit(eval, "__import__('os').environ.get('IMUBENCH_TEST_POOL_MARK')").result() == "changed"
        assert pool.submit(eval, _LOADED).result() == []  # a fresh interpreter
    monkeypatch.delenv("IMUBENCH_TEST_POOL_MARK")
    assert executors.pool_context().get_start_method() == "forkserver"  # the server's state again
    monkeypatch.chdir(tmp_path)
    ctx = executors.pool_context()
    assert ctx.get_start_method() == "spawn"
    with ProcessPoolExecutor(1, mp_context=ctx) as pool:
        assert pool.submit(eval, "__import__('os').getcwd()").result() == str(tmp_path)


def test_the_start_method_can_be_spawn_and_a_wrong_one_is_refused(monkeypatch, tmp_path, no_server_yet):
    monkeypatch.setenv("IMUBENCH_START_METHOD", "spawn")
    assert executors.pool_context().get_start_method() == "spawn"
    monkeypatch.setenv("IMUBENCH_START_METHOD", "fork")
    with pytest.raises(UsageError, match=r"\$IMUBENCH_START_METHOD must be one of forkserver, spawn, got 'fork'"):
        executors.pool_context()
    with pytest.raises(UsageError, match="IMUBENCH_START_METHOD"):  # before anything is written
        imubench.run("madgwick", "synthetic", trials="static_tilted_100hz", out=tmp_path / "r", cache=False)
    assert not (tmp_path / "r").exists()


def test_the_fork_servers_warm_up_never_raises(monkeypatch):
    """An error while warming (numba missing or broken) must not keep the fork server from
    starting: the jobs then report it themselves."""
    from imubench.runner import warm

    def broken(*_):
        raise RuntimeError("numba is broken")

    monkeypatch.setattr(warm, "tilt_q0", broken)
    assert warm.warm() is None


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is used on Linux only")
def test_a_fork_server_started_by_other_code_is_not_used(monkeypatch):
    """Its workers would carry its own preload list and environment: imubench spawns instead."""
    monkeypatch.setattr(executors, "_SERVER_STATE", [])
    monkeypatch.setattr(executors, "_foreign_server", lambda: True)
    assert executors.pool_context().get_start_method() == "spawn"
    assert executors._SERVER_STATE == []


_USER_MAIN = '''
import sys

import numpy as np

import imubench
from imubench.estimators import Estimator, EstimatorTags


class Still(Estimator):
    """Always the identity (a user's class in the __main__ module)."""
    name = "still-main"
    tags = EstimatorTags(family="baseline")

    def __init__(self):
        pass

    def _estimate(self, s):
        return np.tile([1.0, 0, 0, 0], (s.n, 1))


if __name__ == "__main__":
    df = imubench.run([Still()], "synthetic", trials="static_tilted_100hz,slow_rotation_50hz", jobs=2,
                      cache=False, out=sys.argv[1])
    print(df["status"].tolist(), df["error"].tolist())
'''


@pytest.mark.parametrize("how", ["script", "module"])
def test_an_estimator_class_of_the_main_module_reaches_the_workers(tmp_path, how):
    """A user's class defined in the program's __main__ runs in pool workers, whether the program
    is a script (``python bench.py``) or a module (``python -m bench``): a forked worker, like a
    spawned one, imports the main module again (multiprocessing's preparation data) before its
    first task."""
    (tmp_path / "bench.py").write_text(_USER_MAIN)
    cmd = [sys.executable, "bench.py"] if how == "script" else [sys.executable, "-m", "bench"]
    res = subprocess.run([*cmd, str(tmp_path / "out")], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().splitlines()[-1] == "['ok', 'ok'] ['', '']", res.stdout + res.stderr[-2000:]


_EARLY_SERVER = '''
import os
import sys
from multiprocessing import forkserver

import imubench
from imubench.runner import executors

if __name__ == "__main__":
    assert executors.start_pool_server()
    pid = forkserver._forkserver._forkserver_pid
    df = imubench.run("madgwick", "synthetic", trials="static_tilted_100hz,slow_rotation_50hz", jobs=2,
                      out=sys.argv[1], cache=False)
    same = forkserver._forkserver._forkserver_pid == pid and os.waitpid(pid, os.WNOHANG) == (0, 0)
    executors.stop_pool_server()
    gone = forkserver._forkserver._forkserver_pid is None and executors._SERVER_STATE == []
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        pass
    else:
        gone = False
    print(df["status"].tolist(), "same server" if same else "another server", "stopped" if gone else "running")
'''


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is used on Linux only")
@pytest.mark.skipif(executors.default_jobs() < 2, reason="the fork server starts early only with 2 CPUs or more")
def test_a_fork_server_started_ahead_of_the_pool_serves_it_and_is_then_stopped(tmp_path):
    """``start_pool_server`` (what a run calls at its first job to compute) starts the server the
    pool then forks its workers from (no second server); ``stop_pool_server`` kills it, reaps it
    and forgets it."""
    (tmp_path / "early.py").write_text(_EARLY_SERVER)
    res = subprocess.run([sys.executable, "early.py", str(tmp_path / "out")], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().splitlines()[-1] == "['ok', 'ok'] same server stopped", res.stderr[-2000:]


def _pipe_holders(fd: int) -> list[str]:
    """Command lines of the other processes that hold the pipe ``fd`` of this process open, but
    Python's multiprocessing resource tracker (it exits on its own once its clients have) and
    processes in the kernel's last step of exiting (no command line any more)."""
    link = os.readlink(f"/proc/self/fd/{fd}")
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        if int(pid) == os.getpid():
            continue
        try:
            fds = [os.readlink(f"/proc/{pid}/fd/{n}") for n in os.listdir(f"/proc/{pid}/fd")]
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if link in fds and cmdline and "resource_tracker" not in cmdline:
            out.append(cmdline)
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("cached", [False, True])
def test_the_output_of_imubench_run_closes_when_it_exits(tmp_path, cached):
    """A reader of ``imubench run``'s output (a pipe, CI's log, subprocess) gets end-of-file when
    the command exits: the fork server is stopped first, not left to tear its interpreter down
    (~0.3 s) with the pipe open, nor to finish its imports after a run served from the cache.
    Checked without timing: right after the exit no other process holds the pipe."""
    exe = [sys.executable, "-c", "import sys; from imubench.cli import main; sys.argv[0] = 'imubench'; main()"]
    args = ["run", "-q", "-e", "madgwick", "-d", "synthetic", "-t", "static_tilted_100hz", "-j", "2",
            "--out", str(tmp_path / "r")]
    env = dict(os.environ, IMUBENCH_CACHE=str(tmp_path / "cache"))
    if cached:
        subprocess.run([*exe, *args], cwd=tmp_path, env=env, check=True, capture_output=True, timeout=300)
    proc = subprocess.Popen([*exe, *args], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    assert proc.wait(timeout=300) == 0
    assert _pipe_holders(proc.stdout.fileno()) == []
    assert f"1 jobs ({int(cached)} from cache, 0 failed)".encode() in proc.stdout.read()


def test_a_run_starts_the_pool_server_at_its_first_job_to_compute_only_for_a_process_pool(monkeypatch, tmp_path):
    """The server starts while the rest of the run is planned, once a job is known to need it: a
    run served from the cache, or one in this process, starts none."""
    from imubench.runner import api

    calls = []
    monkeypatch.setattr(api, "start_pool_server", lambda: calls.append("start"))
    kw = dict(trials="static_tilted_100hz,slow_rotation_50hz", cache_dir=tmp_path / "cache")
    for k, executor in enumerate(("serial", "process", None)):  # the first fills the cache
        imubench.run("madgwick", "synthetic", executor=executor, out=tmp_path / f"r{k}", **kw)
        assert calls == [], executor
    imubench.run("madgwick", "synthetic", executor="process", out=tmp_path / "cold", cache=False, jobs=2, **kw)
    assert calls == ["start"]


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_run_and_sweep_stop_the_pool_server_once_their_jobs_are_done(monkeypatch, tmp_path, command):
    from click.testing import CliRunner

    from imubench.cli import main
    from imubench.cli import run as run_module
    from imubench.cli import sweep as sweep_module

    calls = []
    module = run_module if command == "run" else sweep_module
    monkeypatch.setattr(module, "stop_pool_server", lambda: calls.append("stop"))
    vary = ["--vary", "rate=50,100"] if command == "sweep" else []
    res = CliRunner().invoke(main, [command, "-q", "-e", "gyro", "-d", "synthetic", "-t", "static_tilted_100hz",
                                    *vary, "--no-cache", "--out", str(tmp_path / "r")])
    assert res.exit_code == 0, res.output
    assert calls and set(calls) == {"stop"}


def test_no_early_fork_server_with_one_cpu_or_spawned_workers(monkeypatch, no_server_yet):
    """With one CPU the server's start-up would only compete with the planning; with
    IMUBENCH_START_METHOD=spawn there is no server to start."""
    monkeypatch.setattr(executors, "default_jobs", lambda: 1)
    assert executors.start_pool_server() is False and executors._SERVER_STATE == []
    monkeypatch.setattr(executors, "default_jobs", lambda: 2)
    monkeypatch.setenv("IMUBENCH_START_METHOD", "spawn")
    assert executors.start_pool_server() is False and executors._SERVER_STATE == []


_PATH_PROBE = '''
import os
import sys
from concurrent.futures import ProcessPoolExecutor

import helper_beside_the_script  # found through the script's folder, not the working directory

from imubench.runner import executors


def seen():
    keys = ("PYTHONSAFEPATH", "PYTHONPATH", "IMUBENCH_SERVER_ENV_RESTORE", "IMUBENCH_TEST_MARK")
    return sys.path, {k: os.environ.get(k) for k in keys}, helper_beside_the_script.VALUE


if __name__ == "__main__":
    ctx = executors.pool_context()
    with ProcessPoolExecutor(1, mp_context=ctx) as pool:
        path, env, value = pool.submit(seen).result()
    mine = [p or os.getcwd() for p in sys.path]
    print(ctx.get_start_method(), path[:len(mine)] == mine, env, value)
'''


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is used on Linux only")
def test_forked_workers_import_from_the_parents_path_and_see_its_environment(tmp_path):
    """The fork server is started with the parent's import path in its environment
    (executors._launch_server); it takes those variables off again, so its workers see the
    parent's environment unchanged, and their path starts with the parent's (a script's own
    modules beside it are found when it runs from another folder)."""
    scripts, elsewhere = tmp_path / "scripts", tmp_path / "elsewhere"
    scripts.mkdir()
    elsewhere.mkdir()
    (scripts / "probe.py").write_text(_PATH_PROBE)
    (scripts / "helper_beside_the_script.py").write_text("VALUE = 'beside'\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONSAFEPATH", "PYTHONPATH")}
    env["IMUBENCH_TEST_MARK"] = "kept"
    res = subprocess.run([sys.executable, str(scripts / "probe.py")], cwd=elsewhere, env=env, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().splitlines()[-1] == (
        "forkserver True {'PYTHONSAFEPATH': None, 'PYTHONPATH': None, 'IMUBENCH_SERVER_ENV_RESTORE': None, "
        "'IMUBENCH_TEST_MARK': 'kept'} beside"), res.stdout + res.stderr[-2000:]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server is used on Linux only")
def test_a_folder_named_imubench_where_the_command_runs_is_not_what_the_workers_import(tmp_path):
    """`imubench run` typed in a folder holding another imubench (a checkout of another version):
    the workers ran that code while this process planned with its own (the cache keys then
    disagreed, so nothing was ever served from the cache, and the results were not the code's
    the manifest names)."""
    shadow = tmp_path / "imubench"
    shadow.mkdir()
    (shadow / "__init__.py").write_text("import os\nopen(os.environ['SHADOW_MARK'], 'w').write('imported')\n"
                                        "raise ImportError('the folder in the working directory was imported')\n")
    mark = tmp_path / "mark"
    env = dict(os.environ, SHADOW_MARK=str(mark), IMUBENCH_CACHE=str(tmp_path / "cache"))
    for out in ("a", "b"):
        res = subprocess.run([str(Path(sys.executable).with_name("imubench")), "run", "-q", "-e", "madgwick", "-d",
                              "synthetic", "-t", "static_tilted_100hz", "-j", "2", "--out", str(tmp_path / out)],
                             cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stdout + res.stderr[-2000:]
    assert not mark.exists()
    import json
    assert json.loads((tmp_path / "b" / "manifest.json").read_text())["jobs_cached"] == 1
