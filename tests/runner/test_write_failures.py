"""Full or read-only disks and damaged manifests (issue 14 §1): a results file that cannot be
written gives one error naming it, the manifest says ``failed`` and the run resumes; files follow
the umask; a manifest that is not one is a named error in ``report``, ``check`` and ``--resume``."""
from __future__ import annotations

import errno
import json
import os
import stat

import numpy as np
import pytest
from click.testing import CliRunner

import imubench
from imubench.cli import main
from imubench.core.metrics import METRICS
from imubench.runner.api import ResultsWriteError

ONE = dict(estimators="gyro,madgwick", datasets="synthetic", trials="static_tilted_100hz,slow_rotation_50hz",
           executor="serial")
CLI = ["run", "-e", "gyro,madgwick", "-d", "synthetic", "-t", "static_tilted_100hz,slow_rotation_50hz",
       "--executor", "serial", "-q"]


def fail_writing(monkeypatch, name: str, code: int = errno.ENOSPC):
    """Make every rename onto a file called ``name`` fail with ``code`` (a full or read-only disk)."""
    real = os.replace

    def replace(src, dst, *a, **kw):
        if os.path.basename(dst) == name:
            raise OSError(code, os.strerror(code))
        return real(src, dst, *a, **kw)

    monkeypatch.setattr(os, "replace", replace)


@pytest.mark.parametrize("name", ["metrics.csv", "metrics.parquet"])
def test_a_results_write_failure_names_the_file_marks_failed_and_resumes(tmp_path, monkeypatch, name):
    out = tmp_path / "run"
    fail_writing(monkeypatch, name)
    with pytest.raises(ResultsWriteError) as info:
        imubench.run(out=out, cache_dir=tmp_path / "cache", **ONE)
    msg = str(info.value)
    assert str(out / name) in msg and "No space left on device" in msg and f"--resume {out}" in msg
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "failed" and str(out / name) in manifest["error"]
    assert not list(out.glob(".*.tmp"))
    monkeypatch.undo()
    df = imubench.run([], [], resume=out)
    assert df["cached"].all() and json.loads((out / "manifest.json").read_text())["status"] == "complete"
    ref = imubench.run(out=tmp_path / "ref", cache=False, **ONE)
    cols = [*METRICS, "n_eval"]
    np.testing.assert_array_equal(df[cols].to_numpy(), ref[cols].to_numpy())


def test_the_cli_gives_one_line_and_exit_2_on_a_full_disk(tmp_path, monkeypatch):
    fail_writing(monkeypatch, "metrics.csv")
    res = CliRunner().invoke(main, [*CLI, "--out", str(tmp_path / "run")])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and "cannot write" in res.output and "metrics.csv" in res.output


def test_a_read_only_run_directory_fails_before_running(tmp_path, monkeypatch):
    fail_writing(monkeypatch, "manifest.json", errno.EROFS)
    with pytest.raises(ResultsWriteError, match="Read-only file system.*nothing ran"):
        imubench.run(out=tmp_path / "run", **ONE)


@pytest.mark.parametrize("umask", [0o022, 0o002])
def test_files_follow_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        imubench.run(out=tmp_path / "run", cache_dir=tmp_path / "cache", **ONE)
    finally:
        os.umask(old)
    files = [tmp_path / "run" / f for f in ("metrics.csv", "metrics.parquet", "manifest.json", "jobs.jsonl")]
    files += list((tmp_path / "cache").rglob("*.json"))
    for f in files:
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~umask, f


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished run directory and a baseline made from it."""
    tmp = tmp_path_factory.mktemp("finished")
    imubench.run(out=tmp / "run", **ONE)
    res = CliRunner().invoke(main, ["check", str(tmp / "run"), "--baseline", str(tmp / "base.json"), "--update"])
    assert res.exit_code == 0, res.output
    return tmp


DAMAGE = {
    "truncated": lambda text: text[: len(text) // 2],
    "binary garbage": lambda text: "\udcff\x00garbage",
    "empty": lambda text: "",
    "a list": lambda text: "[1, 2]",
    "an unknown key": lambda text: json.dumps({**json.loads(text), "surprise": 1}),
    "an unknown config key": lambda text: json.dumps({**json.loads(text),
                                                      "config": {**json.loads(text)["config"], "surprise": 1}}),
    "a value of the wrong type": lambda text: json.dumps({**json.loads(text), "config": "x"}),
    "another format": lambda text: json.dumps({**json.loads(text), "imubench_run": 7}),
}


@pytest.mark.parametrize("how", list(DAMAGE))
@pytest.mark.parametrize("command", ["report --html", "check", "run --resume"])
def test_a_damaged_manifest_is_a_named_error(tmp_path, finished, how, command):
    import shutil

    run_dir = tmp_path / "run"
    shutil.copytree(finished / "run", run_dir)
    path = run_dir / "manifest.json"
    path.write_bytes(DAMAGE[how](path.read_text()).encode("utf-8", "surrogateescape"))
    args = {"report --html": ["report", str(run_dir), "--html", str(tmp_path / "r.html")],
            "check": ["check", str(run_dir), "--baseline", str(finished / "base.json")],
            "run --resume": ["run", "--resume", str(run_dir), "-q"]}[command]
    if how == "an unknown config key" and command != "run --resume":
        pytest.skip("only --resume rebuilds the run from the configuration")
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and str(path) in " ".join(res.output.split())
    assert not isinstance(res.exception, (json.JSONDecodeError, TypeError, KeyError, AttributeError))
