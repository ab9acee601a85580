"""`imubench sweep` end to end on synthetic trials."""
import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.sweep import parse_vary

TRIALS = "slow_rotation_100hz,combined_100hz,rotation_with_breaks_100hz"


def test_sweep_cli_table_plot_and_manifest(tmp_path):
    out = tmp_path / "sw"
    res = CliRunner().invoke(main, ["sweep", "-e", "madgwick,gyro", "-d", "synthetic", "-t", TRIALS,
                                    "--set", "madgwick.beta=0.05",
                                    "--vary", "gyro_bias=0,2deg/s", "--out", str(out), "--executor", "serial"])
    assert res.exit_code == 0, res.output
    summary = pd.read_csv(out / "sweep.csv")
    assert set(summary["vary"]) == {"gyro_bias=0deg/s", "gyro_bias=2deg/s"} and (summary["n"] == 3).all()
    gyro = summary[summary.estimator == "gyro"].set_index("vary")["mean"]
    assert gyro["gyro_bias=2deg/s"] > gyro["gyro_bias=0deg/s"] + 1.0  # 2°/s of bias drifts the floor
    assert (summary["ci_low"] <= summary["mean"]).all() and (summary["mean"] <= summary["ci_high"]).all()
    assert (out / "sweep_inclination.png").stat().st_size > 1000
    assert "gyro_bias=2deg/s" in (out / "sweep.md").read_text()
    jobs = pd.read_csv(out / "metrics.csv")
    assert len(jobs) == 12 and set(jobs["transform"]) == {"gyro_bias=0deg/s", "gyro_bias=2deg/s"}
    man = json.loads((out / "manifest.json").read_text())
    assert man["config"]["transforms"] == [["gyro_bias=0deg/s"], ["gyro_bias=2deg/s"]]
    m = summary.loc[(summary.estimator == "madgwick(beta=0.05)") & (summary.vary == "gyro_bias=0deg/s"), "mean"].iloc[0]
    plain = jobs[(jobs.estimator == "madgwick(beta=0.05)")
                 & (jobs["transform"] == "gyro_bias=0deg/s")]["inclination"].mean()
    assert np.isclose(m, plain)
    # one definition of "95 % CI" in sweeps and reports: the report's bootstrap, resamples and seed
    from imubench.report.stats import bootstrap_ci
    for _, r in summary.iterrows():
        sel = jobs[(jobs.estimator == r["estimator"]) & (jobs["transform"] == r["vary"])]["inclination"]
        assert (r["ci_low"], r["ci_high"]) == pytest.approx(bootstrap_ci(sel.to_numpy()))


def test_sweep_bad_vary_exits_2():
    res = CliRunner().invoke(main, ["sweep", "-e", "gyro", "-d", "synthetic", "--vary", "warp=9"])
    assert res.exit_code == 2 and "unknown transform" in res.output


def test_sweep_marks_estimators_that_saw_the_trials(monkeypatch, tmp_path):
    from imubench.estimators.floors import GyroIntegration
    from imubench.sweep import sweep

    monkeypatch.setattr(GyroIntegration, "seen_trials", lambda self: {"synthetic/slow_rotation_100hz"}, raising=False)
    res = sweep("gyro,acc", "synthetic", "rate=50,100", trials=TRIALS, executor="serial", out=tmp_path / "s")
    seen = res.summary.set_index("estimator")["seen_in_training"]
    assert (seen["gyro"] == 1).all() and (seen["acc"] == 0).all()
    table = res.table()
    assert table["gyro"].str.endswith("†").all() and not table["acc"].str.endswith("†").any()


def test_sweep_in_report_tables_and_html(tmp_path):
    from imubench.report import build_tables
    from imubench.report.html import build_html
    from imubench.sweep import sweep

    res = sweep("madgwick,gyro", "synthetic", "rate=50,100", trials=TRIALS, executor="serial", out=tmp_path / "s")
    (t,) = build_tables(res.jobs, "inclination")
    assert "slow_rotation_100hz@rate=50" in t.rows and "slow_rotation_100hz@rate=100" in t.rows
    page = build_html(res.run_dir)
    assert 'id="sweep"' in page and "rate=50" in page and "data:image/png;base64," in page
    mean = res.summary.loc[(res.summary.estimator == "gyro") & (res.summary.vary == "rate=50"), "mean"].iloc[0]
    assert f"{mean:.2f} [" in page


def test_parse_vary_applies_the_trailing_unit():
    name, specs = parse_vary("gyro_bias=0,0.5,1deg/s")
    assert name == "gyro_bias" and specs == ["gyro_bias=0deg/s", "gyro_bias=0.5deg/s", "gyro_bias=1deg/s"]
    with pytest.raises(ValueError):
        parse_vary("rate=fast")
