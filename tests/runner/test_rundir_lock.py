"""Two runs into one --out (issue 14 §1): the second refuses, naming the first (PID, host); the
lock of a run that is gone is taken over with a note; the lock goes when the run ends."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

import imubench
from imubench.runner.rundir import LOCK, RunLockedError, lock_run_dir

ONE = dict(estimators="gyro", datasets="synthetic", trials="static_tilted_100hz", executor="serial")


def imubench_cmd(*args):
    return [str(Path(sys.executable).with_name("imubench")), *args]


def test_a_second_run_into_a_locked_directory_refuses_naming_the_first(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    lock = lock_run_dir(out, ["imubench", "run", "-e", "madgwick"])
    try:
        res = subprocess.run(imubench_cmd("run", "-e", "gyro", "-d", "synthetic", "-t", "static_tilted_100hz",
                                          "--executor", "serial", "-q", "--out", str(out)),
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 2, res.stderr
        assert "Traceback" not in res.stderr and "in use by another imubench run" in res.stderr
        assert f"PID {os.getpid()} on {platform.node()}" in " ".join(res.stderr.split())
        assert not (out / "metrics.csv").exists() and not (out / "manifest.json").exists()
        with pytest.raises(RunLockedError, match=f"PID {os.getpid()}"):   # the same process, another run
            imubench.run(out=out, **ONE)
    finally:
        lock.release()
    assert not (out / LOCK).exists()
    df = imubench.run(out=out, **ONE)
    assert (df["status"] == "ok").all() and not (out / LOCK).exists()


def test_a_stale_lock_is_taken_over_with_a_note(tmp_path):
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    out = tmp_path / "run"
    out.mkdir()
    (out / LOCK).write_text(json.dumps({"pid": gone.pid, "host": platform.node(), "started": "2026-01-01T00:00:00",
                                        "command": ["imubench", "run"]}))
    notes: list[str] = []
    df = imubench.run(out=out, notice=notes.append, **ONE)
    assert (df["status"] == "ok").all()
    assert len(notes) == 1 and f"stale lock of PID {gone.pid} on {platform.node()}" in notes[0]
    assert json.loads((out / "manifest.json").read_text())["notes"] == notes
    assert not (out / LOCK).exists()


def test_the_lock_is_released_when_the_run_fails(tmp_path, monkeypatch):
    from imubench.runner import api

    def boom(*args, **kwargs):
        raise RuntimeError("executor crashed")

    monkeypatch.setattr(api, "execute", boom)
    with pytest.raises(RuntimeError, match="executor crashed"):
        imubench.run(out=tmp_path / "run", **ONE)
    assert not (tmp_path / "run" / LOCK).exists()
