"""`--compare`: two real runs, per-trial deltas and per-estimator tests."""
import json

import pandas as pd
import pytest
from click.testing import CliRunner

import imubench
from imubench.cli import main
from imubench.report.compare import compare_runs, render_comparison

TRIALS = "slow_rotation_100hz,fast_rotation_200hz,combined_100hz"


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("cmp")
    a = imubench.run(estimators="madgwick,gyro", datasets="synthetic", trials=TRIALS, executor="serial",
                     out=root / "a", cache=False)
    b = imubench.run(estimators="madgwick,acc", datasets="synthetic", trials=TRIALS, executor="serial",
                     out=root / "b", cache=False, params={"madgwick": {"beta": 0.3}})
    # same label for a changed setting, as after a code change
    b.loc[b.estimator == "madgwick(beta=0.3)", "estimator"] = "madgwick"
    b.to_csv(root / "b" / "metrics.csv", index=False)
    (root / "b" / "metrics.parquet").unlink()
    return root / "a", root / "b", a, b


def test_deltas_are_b_minus_a(two_runs):
    _, _, a, b = two_runs
    (c,) = compare_runs(a, b, "inclination", "a", "b")
    j, i = c.columns.index("madgwick"), c.trials.index("combined_100hz")
    va = a.loc[(a.trial == "combined_100hz") & (a.estimator == "madgwick"), "inclination"].iloc[0]
    vb = b.loc[(b.trial == "combined_100hz") & (b.estimator == "madgwick"), "inclination"].iloc[0]
    assert c.delta[i, j] == pytest.approx(vb - va)
    s = c.per_estimator().set_index("estimator")
    assert s.loc["madgwick", "n"] == 3 and s.loc["gyro", "n"] == 0
    assert s.loc["madgwick", "mean_delta"] == pytest.approx(c.delta[:, j].mean())
    assert "only in a: gyro" in c.notes and "only in b: acc" in c.notes
    text = render_comparison([c], "markdown")
    assert f"{va:.2f} → {vb:.2f} ({vb - va:+.2f})" in text and "change per estimator" in text
    data = json.loads(render_comparison([c], "json"))
    cell = next(x for x in data[0]["cells"] if x["trial"] == "combined_100hz" and x["estimator"] == "madgwick")
    assert cell["delta"] == pytest.approx(vb - va) and cell["status_b"] == "ok"


def test_cli_compare(two_runs, tmp_path):
    a, b, _, _ = two_runs
    res = CliRunner().invoke(main, ["report", "--compare", str(a), str(b), "--format", "github"])
    assert res.exit_code == 0, res.output
    assert "| Trial" in res.output and "→" in res.output and "Average (paired trials)" in res.output
    out = tmp_path / "diff.csv"
    res = CliRunner().invoke(main, ["report", "--compare", str(a), str(b), "-o", str(out)])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out)
    assert set(df.columns) >= {"trial", "estimator", "a", "b", "delta"} and len(df) == 9


def test_match_by_name_pairs_default_and_tuned(tmp_path):
    a = imubench.run(estimators="madgwick", datasets="synthetic", trials="combined_100hz", executor="serial",
                     out=tmp_path / "a", cache=False)
    b = imubench.run(estimators="madgwick", datasets="synthetic", trials="combined_100hz", executor="serial",
                     out=tmp_path / "b", cache=False, params={"madgwick": {"beta": 0.05}})
    (c,) = compare_runs(a, b, match="name")
    assert c.columns == ["madgwick"]
    assert "matched by estimator name: madgwick: madgwick → madgwick(beta=0.05)" in c.notes
    assert c.delta[0, 0] == pytest.approx(b["inclination"].iloc[0] - a["inclination"].iloc[0])
    res = CliRunner().invoke(main, ["report", "--compare", str(tmp_path / "a"), str(tmp_path / "b"), "--match", "name"])
    assert res.exit_code == 0 and "→" in res.output
