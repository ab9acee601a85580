"""`imubench check`: a deliberate regression fails, improvements and missing cells are reported."""
import json

import numpy as np
import pytest
from click.testing import CliRunner

import imubench
from imubench.cli import main
from imubench.core import quat as Q
from imubench.estimators.base import _REGISTRY, register_estimator
from imubench.estimators.classical.madgwick import Madgwick
from imubench.report.baseline import check_run, make_baseline, read_baseline

TRIALS = "slow_rotation_100hz,combined_100hz,rotation_with_breaks_100hz"


class TiltedMadgwick(Madgwick):
    """Madgwick plus a constant tilt (deg) set on the class: a stand-in for a code change."""

    TILT_DEG = 0.0

    def _estimate(self, s):
        q = super()._estimate(s)
        return Q.mul(q, Q.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.radians(self.TILT_DEG)))


@pytest.fixture
def tilted():
    register_estimator("t-tilted")(TiltedMadgwick)
    TiltedMadgwick.TILT_DEG = 0.0
    yield TiltedMadgwick
    TiltedMadgwick.TILT_DEG = 0.0
    _REGISTRY.pop("t-tilted", None)


def _run(out, estimators="t-tilted,gyro"):
    imubench.run(estimators=estimators, datasets="synthetic", trials=TRIALS, executor="serial", out=out, cache=False)
    return out


def test_deliberate_regression_fails_the_check(tilted, tmp_path):
    runner = CliRunner()
    base = tmp_path / "baseline.json"
    good = _run(tmp_path / "good")
    res = runner.invoke(main, ["check", str(good), "--baseline", str(base), "--update"])
    assert res.exit_code == 0 and "baseline written" in res.output
    data = read_baseline(base)
    assert set(data["cells"]["synthetic"]) == set(TRIALS.split(","))
    assert set(data["cells"]["synthetic"]["combined_100hz"]["gyro"]) == {"inclination", "total_aligned",
                                                                         "total_yawfree"}
    res = runner.invoke(main, ["check", str(good), "--baseline", str(base)])
    assert res.exit_code == 0 and "check passed" in res.output and "0 regression" in res.output

    tilted.TILT_DEG = 3.0                     # the "code change": 3 deg more tilt everywhere
    bad = _run(tmp_path / "bad")
    res = runner.invoke(main, ["check", str(bad), "--baseline", str(base)])
    assert res.exit_code == 1, res.output
    assert "check FAILED" in res.output and "regression" in res.output and "t-tilted" in res.output
    lines = [line for line in res.output.splitlines() if "regression" in line and "combined_100hz" in line]
    assert any("inclination" in line for line in lines)
    assert not any("gyro" in line for line in res.output.splitlines() if line.startswith("│ regression"))
    # the JSON findings carry the numbers
    res = runner.invoke(main, ["check", str(bad), "--baseline", str(base), "--format", "json", "--limit", "0"])
    out = json.loads(res.output)
    f = next(x for x in out["findings"] if x["trial"] == "combined_100hz" and x["metric"] == "inclination")
    assert out["failed"] is True and f["kind"] == "regression" and f["delta"] > 1.0
    assert f["baseline"] == pytest.approx(data["cells"]["synthetic"]["combined_100hz"]["t-tilted"]["inclination"])
    # a tolerance wide enough lets it pass
    assert runner.invoke(main, ["check", str(bad), "--baseline", str(base), "--tolerance", "100"]).exit_code == 0


def test_improvements_missing_and_new_cells(metrics, run_dir):
    base = make_baseline(metrics, json.loads((run_dir / "manifest.json").read_text()))
    df = metrics.copy()
    sel = (df.estimator == "madgwick") & (df.trial == "combined_100hz")
    df.loc[sel, "inclination"] *= 0.5                                    # improvement
    df = df[~((df.estimator == "acc") & (df.trial == "slow_rotation_100hz"))]   # missing cell
    df.loc[(df.estimator == "gyro") & (df.trial == "fast_rotation_200hz"), "status"] = "failed"
    r = check_run(df, base)
    kinds = {(x.kind, x.trial, x.estimator) for x in r.findings.itertuples()}
    assert ("improvement", "combined_100hz", "madgwick") in kinds
    assert ("missing", "slow_rotation_100hz", "acc") in kinds and ("failed", "fast_rotation_200hz", "gyro") in kinds
    assert r.failed and r.count("regression") == 0
    ok = metrics.copy()
    ok.loc[sel, "inclination"] *= 0.5
    r = check_run(ok, base)
    assert not r.failed and r.count("improvement") == 1 and check_run(ok, base, strict=True).failed
    # an estimator the baseline lacks is "new", and one the run lacks is "missing" (one finding)
    extra = metrics.copy()
    extra.loc[extra.estimator == "acc", "estimator"] = "acc2"
    r = check_run(extra, base)
    found = {(x.kind, x.trial, x.estimator) for x in r.findings.itertuples()}
    assert {("missing", "*", "acc"), ("new", "*", "acc2")} <= found


def test_absent_dataset_is_a_note_and_update_keeps_it(metrics, run_dir):
    base = make_baseline(metrics)
    base["cells"]["broad"] = {"01_x": {"madgwick": {"inclination": 1.0}}}
    r = check_run(metrics, base)
    assert not r.failed and any("'broad' is in the baseline but not in this run" in n for n in r.notes)
    assert check_run(metrics, base, strict=True).failed
    new = make_baseline(metrics, previous=base)
    assert new["cells"]["broad"] == base["cells"]["broad"] and new["kept_from_previous"] == ["broad"]


def test_learned_estimators_are_not_recorded(metrics):
    df = metrics.copy()
    df.loc[df.estimator == "madgwick", "family"] = "learned"
    base = make_baseline(df)
    assert base["excluded_estimators"] == ["madgwick"]
    assert all("madgwick" not in per for per in base["cells"]["synthetic"].values())
    cells = make_baseline(df, include_learned=True)["cells"]["synthetic"]
    assert "madgwick" in {e for per in cells.values() for e in per}
    assert check_run(df, base).count("new") == 0


def test_small_changes_within_the_absolute_floor_pass(metrics):
    base = make_baseline(metrics)
    df = metrics.copy()
    df["inclination"] += 0.009           # below the 0.01 deg floor, even where 5 % would be smaller
    assert not check_run(df, base).failed
    df["inclination"] += 0.5
    assert check_run(df, base).count("regression") > 0


def test_bad_baseline_file(tmp_path, run_dir):
    (tmp_path / "b.json").write_text("{}")
    res = CliRunner().invoke(main, ["check", str(run_dir), "--baseline", str(tmp_path / "b.json")])
    assert res.exit_code == 2 and "not an imubench baseline" in res.output
    res = CliRunner().invoke(main, ["check", str(run_dir), "--baseline", str(tmp_path / "none.json")])
    assert res.exit_code == 2 and "--update" in res.output
