"""The registered learned estimators: lazy registration, per-sample output, seen-trials API, RIANN."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from imubench.core import quat as Q
from imubench.core.metrics import evaluate
from imubench.estimators import get_estimator, list_estimators
from imubench.estimators.learned.checkpoint import save_checkpoint
from imubench.estimators.learned.models import (
    GatedCFEstimator,
    GRUEstimator,
    ModelAEstimator,
    ModelBEstimator,
    ModelCEstimator,
    TrialKeySet,
)
from imubench.estimators.learned.networks import build_network

ESTS = {"modela": ModelAEstimator, "modelb": ModelBEstimator, "modelc": ModelCEstimator, "gru": GRUEstimator,
        "grucf": GatedCFEstimator}


def test_registered_lazily_without_importing_torch():
    names = set(list_estimators())
    assert {"modela", "modelb", "modelc", "gru", "grucf", "riann"} <= names
    code = ("import sys, imubench.estimators as e; e.list_estimators(); e.estimator_class('madgwick'); "
            "print('torch' in sys.modules, 'onnxruntime' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


@pytest.mark.parametrize("arch", sorted(ESTS))
def test_estimate_every_sample_from_checkpoint(arch, tiny, tmp_path, moving_trial):
    torch.manual_seed(0)
    net = build_network(arch, **tiny[arch])
    path = save_checkpoint(tmp_path / f"{arch}.pt", net, {"train_trials": ["synthetic/x"], "val_trials": []})
    params = {"weights": str(path)} | ({} if arch == "grucf" else {"device": "cpu"})
    est = get_estimator(arch.upper(), **params)
    q = est.estimate(moving_trial)
    assert q.shape == (moving_trial.n, 4) and np.all(np.isfinite(q))
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(Q.heading(q), 0.0, atol=1e-4)
    assert est.tags.family == "learned" and not est.tags.estimates_heading
    # tiny window 20: 10 ahead, + 1 for the next estimate at the default stride 2
    assert est.tags.lookahead_samples == (0 if arch in ("gru", "grucf") else 11)
    assert est.seen_trials() == {"synthetic/x"} and "synthetic/x" in est.seen_trials()
    assert est.saw_trial("synthetic/x") and not est.saw_trial("synthetic/y")


def test_strided_inference_close_to_dense(tiny, moving_trial):
    torch.manual_seed(0)
    net = build_network("modelc", **tiny["modelc"])
    dense = ModelCEstimator.from_network(net, stride=1, device="cpu").estimate(moving_trial)
    strided = ModelCEstimator.from_network(net, stride=4, device="cpu").estimate(moving_trial)
    np.testing.assert_allclose(strided[::4], dense[::4], atol=1e-6)   # exact at the evaluated targets
    ang = 2 * np.arccos(np.clip(np.abs(np.sum(dense * strided, axis=1)), 0, 1))
    assert np.degrees(ang).max() < 5.0


def test_window_estimator_on_trial_shorter_than_window(tiny, short_trial):
    net = build_network("modela", **tiny["modela"])
    tr = short_trial.replace(t=short_trial.t[:7], gyr=short_trial.gyr[:7], acc=short_trial.acc[:7],
                             mag=short_trial.mag[:7], quat_ref=short_trial.quat_ref[:7], eval_mask=None)
    q = ModelAEstimator.from_network(net, device="cpu").estimate(tr)
    assert q.shape == (7, 4) and np.all(np.isfinite(q))


def test_trial_key_set_patterns():
    s = TrialKeySet({"broad/*", "repoimu/TStick_Test02_Trial1"})
    assert "broad/09_undisturbed_fast_rotation_with_breaks_B" in s
    assert "repoimu/TStick_Test02_Trial1" in s and "repoimu/TStick_Test02_Trial2" not in s


def test_riann_pretrained(short_trial):
    est = get_estimator("riann")
    q = est.estimate(short_trial)
    assert q.shape == (short_trial.n, 4)
    assert evaluate(short_trial, q)["inclination"] < 2.0
    assert "broad/anything" in est.seen_trials() and est.saw_trial("broad/x") and not est.saw_trial("synthetic/x")
    assert est.tags.causal and est.tags.lookahead_samples == 0 and not est.tags.trainable
