"""`imubench sweep` shows progress like run and takes --quiet, --resume and --timeout."""
from __future__ import annotations

import json

import pandas as pd
from click.testing import CliRunner

from imubench.cli import main

BASE = ["sweep", "-e", "madgwick", "-d", "synthetic", "-t", "static_tilted_100hz", "--vary", "rate=50,100",
        "--executor", "serial"]


def test_sweep_progress_quiet_and_resume(tmp_path, monkeypatch):
    monkeypatch.setenv("IMUBENCH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "sw"
    res = CliRunner().invoke(main, [*BASE, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "imubench sweep" in res.stderr and "2/2" in res.stderr          # the progress bar, as run's
    assert "varying rate" in res.stdout and "madgwick" in res.stdout
    quiet = CliRunner().invoke(main, [*BASE, "--out", str(tmp_path / "q"), "--quiet"])
    assert quiet.exit_code == 0, quiet.output
    assert quiet.stdout.strip() == "" and "imubench sweep" not in quiet.stderr
    assert (tmp_path / "q" / "sweep.csv").is_file() and (tmp_path / "q" / "sweep.md").is_file()
    again = CliRunner().invoke(main, [*BASE, "--resume", str(out)])
    assert again.exit_code == 0, again.output
    df = pd.read_csv(out / "metrics.csv")
    assert len(df) == 2 and df["cached"].all()                            # finished jobs are not recomputed
    other = CliRunner().invoke(main, [*BASE[:-4], "--vary", "rate=25", "--executor", "serial", "--resume", str(out)])
    assert other.exit_code == 2 and "is not this sweep's run" in other.output


def test_sweep_timeout_fails_jobs_not_the_sweep(tmp_path, monkeypatch):
    monkeypatch.setenv("IMUBENCH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "t"
    res = CliRunner().invoke(main, [*BASE, "--out", str(out), "--timeout", "1e-9", "--no-cache"])
    assert res.exit_code == 0, res.output
    summary = pd.read_csv(out / "sweep.csv")
    assert (summary["failed"] == 1).all()
    df = pd.read_csv(out / "metrics.csv")
    assert df["error"].str.contains("timeout").all()
    assert json.loads((out / "manifest.json").read_text())["config"]["timeout"] == 1e-9
