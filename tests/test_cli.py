"""The CLI end to end through click's test runner, and the plugin entry points in a real subprocess."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
from click.testing import CliRunner

from imubench.cli import main

TRIALS = "static_tilted_100hz,slow_rotation_100hz"


def test_run_then_report(tmp_path):
    runner = CliRunner()
    out = tmp_path / "run"
    res = runner.invoke(main, ["run", "--estimators", "madgwick,gyro", "--datasets", "synthetic", "--trials", TRIALS,
                               "--out", str(out), "--set", "madgwick.beta=0.05", "--executor", "serial"])
    assert res.exit_code == 0, res.output
    assert "slow_rotation_100hz" in res.output and "Average" in res.output
    assert (out / "metrics.csv").is_file() and (out / "boxplot_synthetic_inclination.png").stat().st_size > 1000
    df = pd.read_csv(out / "metrics.csv")
    assert set(df["estimator"]) == {"madgwick(beta=0.05)", "gyro"}
    man = json.loads((out / "manifest.json").read_text())
    assert man["command"] == ["imubench", "run", "--estimators", "madgwick,gyro", "--datasets", "synthetic",
                              "--trials", TRIALS, "--out", str(out), "--set", "madgwick.beta=0.05",
                              "--executor", "serial"]

    res = runner.invoke(main, ["report", str(out), "--format", "markdown", "--metric", "total_aligned"])
    assert res.exit_code == 0, res.output
    value = df.loc[(df.trial == "slow_rotation_100hz") & (df.estimator == "gyro"), "total_aligned"].iloc[0]
    assert f"{value:.2f}" in res.output and "| Trial" in res.output

    res = runner.invoke(main, ["report", str(out), "--output", str(tmp_path / "t.tex"), "--no-plots"])
    tex = (tmp_path / "t.tex").read_text()
    assert res.exit_code == 0 and "\\begin{table*}" in tex and "\\toprule" in tex and "madgwick(beta=0.05)" in tex


def test_report_marks_heading_metrics_na_for_6d(tmp_path):
    runner = CliRunner()
    out = tmp_path / "run"
    assert runner.invoke(main, ["run", "-e", "madgwick", "-d", "synthetic", "-t", TRIALS, "--out", str(out), "-q",
                                "--executor", "serial"]).exit_code == 0
    res = runner.invoke(main, ["report", str(out), "--format", "csv", "--metric", "heading", "--no-plots"])
    assert res.exit_code == 0 and "n/a" in res.output


def test_unknown_names_exit_2_with_valid_list():
    runner = CliRunner()
    res = runner.invoke(main, ["run", "--estimators", "madgwik", "--datasets", "synthetic"])
    assert res.exit_code == 2
    assert "madgwick" in res.output and "Valid estimators" in res.output
    res = runner.invoke(main, ["run", "--estimators", "madgwick", "--datasets", "nosuch"])
    assert res.exit_code == 2 and "Valid datasets" in res.output


def test_failed_jobs_exit_3(tmp_path):
    from imubench.estimators.base import _REGISTRY, Estimator, register_estimator

    class Boom(Estimator):
        def __init__(self):
            pass

        def _estimate(self, s):
            raise RuntimeError("kaputt")

    register_estimator("t-boom")(Boom)
    try:
        res = CliRunner().invoke(main, ["run", "-e", "t-boom,gyro", "-d", "synthetic", "-t", "static_tilted_100hz",
                                        "--out", str(tmp_path / "r"), "--executor", "serial"])
    finally:
        _REGISTRY.pop("t-boom", None)
    assert res.exit_code == 3 and "kaputt" in res.output


def test_listing_commands():
    runner = CliRunner()
    res = runner.invoke(main, ["estimators"])
    assert res.exit_code == 0 and "madgwick" in res.output and "gyro" in res.output


def test_entry_point_plugins_appear(tmp_path, make_plugin):
    """A third-party package declaring `imubench.estimators` / `imubench.datasets` entry points."""
    source = textwrap.dedent('''
        import numpy as np
        from imubench.estimators import Estimator, EstimatorTags
        from imubench.datasets.synthetic import SyntheticDataset

        class Identity(Estimator):
            """Always the identity (a test plugin)."""
            tags = EstimatorTags(family="baseline")
            def __init__(self):
                pass
            def _estimate(self, s):
                return np.tile([1.0, 0, 0, 0], (s.n, 1))

        class Mini(SyntheticDataset):
            def trial_names(self):
                return super().trial_names()[:1]
    ''')
    env = make_plugin("imubench_testplugin", source,
                      {"imubench.estimators": {"plugin-identity": "imubench_testplugin:Identity"},
                       "imubench.datasets": {"plugin-mini": "imubench_testplugin:Mini"}})
    env["COLUMNS"] = "250"
    code = ("import imubench; print(imubench.list_estimators()); print(imubench.list_datasets());"
            "df = imubench.run('plugin-identity', 'plugin-mini', executor='serial', out={!r});"
            "print(df['status'].tolist())".format(str(tmp_path / "out")))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert "plugin-identity" in lines[0] and "plugin-mini" in lines[1] and lines[2] == "['ok']"
    cli = Path(sys.executable).with_name("imubench")
    res = subprocess.run([str(cli), "estimators"], capture_output=True, text=True, env=env, timeout=120)
    assert "plugin-identity" in res.stdout


BAD_VARY = ["sweep", "-e", "gyro", "-d", "synthetic", "--vary", "rate"]


def test_a_usage_error_is_one_line_and_exit_2():
    res = CliRunner().invoke(main, BAD_VARY)
    assert res.exit_code == 2 and isinstance(res.exception, SystemExit)
    assert res.output == "error: --vary expects NAME=V1,V2,…[UNIT], got 'rate'\n"


def test_a_bug_shows_its_traceback_and_debug_shows_every_traceback(tmp_path, monkeypatch):
    import imubench.cli.report as cli_report
    from imubench.core.errors import UsageError

    def bug(run_dir):
        raise ValueError("operands could not be broadcast")  # a ValueError that is no usage error

    monkeypatch.setattr(cli_report, "read_metrics", bug)
    res = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert res.exit_code == 1 and isinstance(res.exception, ValueError)  # not turned into exit 2
    assert "operands could not be broadcast" not in res.output
    # --debug: a usage error propagates too, traceback and all
    res = CliRunner().invoke(main, ["--debug", *BAD_VARY])
    assert res.exit_code == 1 and isinstance(res.exception, UsageError) and "--vary expects" in str(res.exception)
    # as a process: the traceback is printed
    code = textwrap.dedent(f"""
        import sys
        import imubench.cli.report as r
        def bug(run_dir):
            raise ValueError("operands could not be broadcast")
        r.read_metrics = bug
        from imubench.cli import main
        main(["report", {str(tmp_path)!r}])
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 1 and "Traceback" in proc.stderr and "read_metrics" not in proc.stdout
    assert proc.stderr.strip().endswith("ValueError: operands could not be broadcast")
