"""One declaration makes a learned model: a tiny window model declared in a plugin file is listed by
the registry, trained by `imubench train --plugin`, reproduced from its checkpoint and run."""
from __future__ import annotations

import textwrap

import numpy as np
import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.core.metrics import evaluate
from imubench.estimators import get_estimator, list_estimators
from imubench.estimators.base import _REGISTRY
from imubench.estimators.learned import declarations
from imubench.estimators.learned.checkpoint import load_checkpoint, read_checkpoint
from imubench.estimators.learned.declarations import LearnedModel, declare_learned_model, learned_model
from imubench.training.config import TrainConfig

TRIALS = "slow_rotation_50hz,static_tilted_100hz,slow_rotation_100hz"

PLUGIN = '''
"""A tiny window model: one hidden layer over the flattened window, declared in one place."""
import torch
from torch import nn

from imubench.estimators.learned.declarations import LearnedModel, declare_learned_model
from imubench.estimators.learned.models import WindowEstimator
from imubench.estimators.learned.networks import WindowNet


class TinyMLP(WindowNet):
    arch = "tinymlp"

    def __init__(self, window=100, hidden=32, noise_std=0.0, input_rate=0.0):
        super().__init__(window, noise_std, input_rate)
        self.hidden = hidden
        self.body = nn.Sequential(nn.Linear(6 * window + 1, hidden), nn.Tanh(), nn.Linear(hidden, 4))

    def config(self):
        return {"window": self.window, "hidden": self.hidden, "noise_std": self.noise_std,
                "input_rate": self.input_rate}

    def forward(self, acc, gyr, fs):
        a, g, f = self._inputs(acc, gyr, fs)
        return self._head(self.body(torch.cat([a.flatten(1), g.flatten(1), f], dim=-1)))


class TinyMLPEstimator(WindowEstimator):
    """Tiny MLP over 20-sample windows (a test model)."""

    arch = "tinymlp"


declare_learned_model(LearnedModel("tinymlp", TinyMLP, TinyMLPEstimator, "window",
                                   network_defaults={"window": 20, "hidden": 8}, batch_size=50))
'''


@pytest.fixture
def plugin(tmp_path):
    path = tmp_path / "tiny_model.py"
    path.write_text(textwrap.dedent(PLUGIN))
    yield path
    declarations._MODELS.pop("tinymlp", None)
    _REGISTRY.pop("tinymlp", None)


def test_a_declared_model_trains_reproduces_and_runs(plugin, tmp_path):
    out = tmp_path / "run"
    args = ["train", "--plugin", str(plugin), "--model", "TinyMLP", "--datasets", "synthetic", "--trials", TRIALS,
            "--epochs", "2", "--windows-per-epoch", "200", "--stride", "5", "--val-stride", "20", "--quiet",
            "--out", str(out)]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    spec = learned_model("tinymlp")
    assert "tinymlp" in list_estimators() and spec.kind == "window" and spec.default_batch_size == 50
    best = out / "best.pt"
    net, meta = load_checkpoint(best, expected_arch="tinymlp")
    assert meta["config"] == {"window": 20, "hidden": 8, "noise_std": 0.0, "input_rate": 0.0}   # declared defaults
    assert meta["training"]["plugins"] == [str(plugin.resolve())] and meta["lookahead_samples"] == 10
    history = (out / "log.csv").read_text().splitlines()
    assert len(history) == 3 and history[2].split(",")[-2] == "400"      # 2 epochs × 200 windows seen
    # the trainer drew batches of the declared size: 200 windows in 4 steps
    cfg = TrainConfig(model="tinymlp", datasets=["synthetic"], out=str(tmp_path / "x"))
    assert cfg.effective_batch_size == 50 and cfg.effective_grad_clip == 0.0 and not cfg.is_sequence

    again = CliRunner().invoke(main, ["train", "--reproduce", str(best), "--out", str(tmp_path / "again")])
    assert again.exit_code == 0, again.output
    assert "bit-identical" in again.output
    assert read_checkpoint(tmp_path / "again" / "best.pt")["weights_sha256"] == read_checkpoint(best)["weights_sha256"]

    from imubench.datasets import load_dataset
    trial = load_dataset("synthetic", trials="slow_rotation_100hz")[0]
    est = get_estimator("tinymlp", weights=str(best), device="cpu", stride=1)
    q = est.estimate(trial)
    assert q.shape == (trial.n, 4) and np.all(np.isfinite(q))
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    assert est.tags.lookahead_samples == 10 and est.seen_trials()
    assert np.isfinite(evaluate(trial, q)["inclination"])


def test_declarations_are_checked():
    with pytest.raises(ValueError, match="kind must be one of window, sequence"):
        LearnedModel("x", "m:N", "m:E", "frames")
    with pytest.raises(ValueError, match="unknown model 'nosuch'; models: modela, modelb, modelc, gru, grucf"):
        learned_model("nosuch")
    with pytest.raises(Exception, match="declared twice"):
        declare_learned_model(LearnedModel("modela", "m:N", "m:E", "window"))
    assert declare_learned_model(learned_model("modela")) is learned_model("modela")     # the same again: no-op
    gru, grucf = learned_model("gru"), learned_model("grucf")
    assert gru.default_batch_size == 32 and gru.default_grad_clip == 1.0
    assert gru.advance_function().__name__ == "gru_advance"
    assert grucf.advance_function().__name__ == "gatedcf_advance"
    with pytest.raises(ValueError, match="burn_in is for a model declared with `advance`"):
        TrainConfig(model="modela", datasets=["synthetic"], out="x", burn_in=True)
    bad = LearnedModel("wrongarch", "imubench.estimators.learned.networks:ModelA",
                       "imubench.estimators.learned.models:ModelAEstimator", "window")
    with pytest.raises(TypeError, match="has arch 'modela', expected 'wrongarch'"):
        bad.network_class()
