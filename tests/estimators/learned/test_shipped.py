"""The weights shipped in the package: present, loadable, never trained or validated on BROAD test trials."""
from __future__ import annotations

import numpy as np
import pytest

from imubench.estimators import get_estimator
from imubench.estimators.learned.checkpoint import read_checkpoint
from imubench.estimators.learned.models import shipped_weights

BROAD_TEST = {"09", "10", "14", "24", "27", "31", "32", "33", "34", "36"}
ARCHS = ["modela", "modelb", "modelc", "gru", "grucf"]


@pytest.mark.parametrize("arch", ARCHS)
def test_shipped_checkpoint_metadata(arch):
    path = shipped_weights(arch)
    assert path.is_file(), f"shipped weights missing: {path}"
    assert path.stat().st_size < 20e6, "shipped checkpoints must stay small"
    meta = read_checkpoint(path)["metadata"]
    assert meta["arch"] == arch and meta["train_trials"] and meta["val_trials"]
    seen = set(meta["train_trials"]) | set(meta["val_trials"])
    assert set(meta["train_trials"]).isdisjoint(meta["val_trials"])
    leaked = {k for k in seen if k.startswith("broad/") and k.split("/", 1)[1][:2] in BROAD_TEST}
    assert not leaked, f"{arch} saw BROAD test trials: {leaked}"
    assert np.isfinite(meta["val_incl_deg"]) and meta["training_seconds"] > 0
    assert meta["code_version"]["source_sha256"]


@pytest.mark.parametrize("arch", ARCHS)
def test_shipped_estimator_runs(arch, moving_trial):
    est = get_estimator(arch, **({} if arch == "grucf" else {"device": "cpu"}))
    q = est.estimate(moving_trial)
    assert q.shape == (moving_trial.n, 4) and np.all(np.isfinite(q))
    assert "broad/01_undisturbed_slow_rotation_A" in est.seen_trials() or "broad/02_undisturbed_slow_rotation_B" in est.seen_trials()
    assert not est.saw_trial("broad/09_undisturbed_fast_rotation_with_breaks_B")
