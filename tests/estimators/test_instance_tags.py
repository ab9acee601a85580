"""Tags belong to the estimator instance: a window-20 checkpoint gives look-ahead 10, not the
class's 50, in ``est.tags``, metrics.csv, the manifest, the report, the checks and `imubench estimators`."""
import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import imubench
import imubench.cli
from imubench.estimators import Estimator, EstimatorTags, checks, get_estimator

torch = pytest.importorskip("torch")

from imubench.estimators.learned import models  # noqa: E402
from imubench.estimators.learned.checkpoint import save_checkpoint  # noqa: E402
from imubench.estimators.learned.networks import build_network  # noqa: E402

TRIAL = "slow_rotation_50hz"


@pytest.fixture(scope="module")
def window20(tmp_path_factory):
    """A modelc checkpoint of window 20 (10 samples of look-ahead), tiny widths."""
    torch.manual_seed(0)
    net = build_network("modelc", window=20, filters=4, lstm=4, dense=8, noise_std=0.0)
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "modelc_w20.pt", net, {"train_trials": []})


def test_instance_tags_follow_the_checkpoint_before_any_estimate(window20):
    est = get_estimator("modelc", weights=str(window20), device="cpu")
    assert type(est).tags.lookahead_samples == 51          # the class's declaration (window 100, stride 2)
    assert est.get_tags().lookahead_samples == 11          # window 20 -> 10 samples ahead, + 1 for stride 2
    assert est.clone(stride=1).tags.lookahead_samples == 10
    assert est.tags == est.get_tags() and not est.tags.causal and est.tags.family == "learned"
    shipped = get_estimator("modelc", device="cpu").tags          # window 100 fed at 50 Hz: in seconds
    assert shipped.lookahead_samples == 0 and shipped.lookahead_seconds == pytest.approx(1.24)


@pytest.mark.parametrize(("input_rate", "fs", "stride"), [(0.0, 100.0, 1), (0.0, 100.0, 3), (50.0, 286.0, 2),
                                                          (40.0, 100.0, 1)])
def test_declared_lookahead_bounds_the_future_an_output_depends_on(input_rate, fs, stride):
    """Perturbing every sample after k + lookahead_for(fs) leaves outputs 0 … k unchanged, and the
    bound is tight enough that perturbing from a few samples earlier changes output k (a network
    fed at a fixed input rate: the look-ahead is fixed in seconds, the resampling filter included)."""
    from imubench.datasets.synthetic import TrialSpec, generate_trial
    from imubench.estimators.learned.models import ModelCEstimator

    torch.manual_seed(1)
    net = build_network("modelc", window=20, filters=4, lstm=4, dense=8, noise_std=0.0, input_rate=input_rate)
    est = ModelCEstimator.from_network(net.eval(), stride=stride, device="cpu")
    tags = est.tags
    assert (tags.lookahead_seconds > 0) == (input_rate > 0) and not tags.causal
    look = tags.lookahead_for(fs)
    trial = generate_trial(TrialSpec("moving", fs, 8.0, 60.0, (0.1, 1.0), 2.0, ("test",)), 3)
    base = est.estimate(trial)
    rng = np.random.default_rng(0)
    k = trial.n // 2
    for start, changes in ((k + look + 1, False), (k + max(look // 2, 1), True)):
        gyr, acc = trial.gyr.copy(), trial.acc.copy()
        gyr[start:] += rng.normal(0.0, 1.0, gyr[start:].shape)
        acc[start:] += rng.normal(0.0, 3.0, acc[start:].shape)
        q = est.estimate(trial.replace(gyr=gyr, acc=acc))
        d = np.max(np.abs(np.abs(np.sum(q[:k + 1] * base[:k + 1], axis=1)) - 1.0))
        assert (d > 1e-6) == changes, (start, look, d)


def test_tags_are_read_only_on_an_instance_and_declared_per_class():
    class Fixed(Estimator):
        tags = EstimatorTags(uses_mag=True, estimates_heading=True)

    class Loaded(Fixed):
        def get_tags(self):
            return EstimatorTags(causal=False, lookahead_samples=7)

    assert Fixed.tags.uses_mag and Fixed().tags == Fixed.tags and Estimator().tags == EstimatorTags()
    assert Loaded.tags == Fixed.tags and Loaded().tags.lookahead_samples == 7
    with pytest.raises(AttributeError, match="get_tags"):
        Fixed().tags = EstimatorTags()


def test_run_records_the_instance_lookahead(window20, tmp_path):
    df = imubench.run("modelc", "synthetic", trials=TRIAL, executor="serial", out=tmp_path / "r",
                      params={"modelc": {"weights": str(window20), "device": "cpu"}})
    assert list(df["status"]) == ["ok"], df["error"].tolist()
    assert pd.read_csv(tmp_path / "r" / "metrics.csv")["lookahead_samples"].tolist() == [11]   # 10 + 1 (stride 2)
    man = json.loads((tmp_path / "r" / "manifest.json").read_text())
    (info,) = man["estimators"].values()
    assert info["tags"]["lookahead_samples"] == 11
    res = CliRunner().invoke(imubench.cli.main, ["report", str(tmp_path / "r"), "--format", "json", "--no-plots"])
    assert res.exit_code == 0, res.output
    (shown,) = json.loads(res.output)[0]["estimators"].values()
    assert shown["lookahead"] == "11 (0.22 s)"   # at 50 Hz


def test_checks_use_the_instance_tags(monkeypatch):
    """check_causal applies to an instance whose loaded tags give it a bounded look-ahead,
    although its class declares neither causality nor a look-ahead."""
    class Declared(Estimator):
        tags = EstimatorTags(causal=False)

    class Bounded(Declared):
        def get_tags(self):
            return EstimatorTags(causal=False, lookahead_samples=3)

        def _estimate(self, s):
            import numpy as np
            return np.tile([1.0, 0.0, 0.0, 0.0], (s.n, 1))

    monkeypatch.setattr(checks, "make_estimator", lambda name: {"declared": Declared, "bounded": Bounded}[name]())
    monkeypatch.setattr(checks, "estimator_class", lambda name: {"declared": Declared, "bounded": Bounded}[name])
    assert checks.run_check("declared", "check_causal").status == "skipped"
    assert checks.run_check("bounded", "check_causal").status == "passed"
    assert "check_causal" in [c.name for c in checks.checks_for("bounded")]


def test_estimators_listing_shows_the_shipped_checkpoints_lookahead(window20, tmp_path, monkeypatch):
    """`imubench estimators` reads the tags of a default instance: shipped weights of window 20
    list look-ahead 11 (10, + 1 for the default stride 2)."""
    (tmp_path / "modelc.pt").write_bytes(window20.read_bytes())
    monkeypatch.setattr(models, "WEIGHTS_DIR", tmp_path)
    res = CliRunner().invoke(imubench.cli.main, ["estimators"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    row = next(line for line in res.output.splitlines() if " modelc " in line)
    cells = [c.strip() for c in row.split("│") if c.strip()]
    assert cells[:6] == ["modelc", "learned", "6D", "no", "no", "11"]
