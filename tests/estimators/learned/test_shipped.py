"""The weights shipped in the package: present, loadable, never trained or validated on BROAD test trials."""
from __future__ import annotations

import numpy as np
import pytest

from imubench.datasets import get_dataset
from imubench.datasets.config import dataset_entry
from imubench.estimators import get_estimator
from imubench.estimators.learned.checkpoint import read_checkpoint
from imubench.estimators.learned.models import shipped_weights

#: the paper's BROAD test trials by number, from the catalogue (datasets.toml, split broad:test)
BROAD_TEST = sorted(dataset_entry("broad")["splits"]["test"])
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
    assert len(BROAD_TEST) == 16, f"the catalogue's broad:test lists {len(BROAD_TEST)} trials, the paper 16"
    leaked = {k for k in seen if k.startswith("broad/") and int(k.split("/", 1)[1][:2]) in BROAD_TEST}
    assert not leaked, f"{arch} saw BROAD test trials: {leaked}"
    assert np.isfinite(meta["val_incl_deg"]) and meta["training_seconds"] > 0
    assert meta["code_version"]["source_sha256"]
    assert meta["val_incl_deg"] == pytest.approx(np.mean(list(meta["val_per_trial"].values())))


@pytest.mark.parametrize("arch", ARCHS)
def test_shipped_estimator_runs(arch, moving_trial):
    est = get_estimator(arch, **({} if arch == "grucf" else {"device": "cpu"}))
    q = est.estimate(moving_trial)
    assert q.shape == (moving_trial.n, 4) and np.all(np.isfinite(q))
    seen = est.seen_trials()
    assert "broad/01_undisturbed_slow_rotation_A" in seen or "broad/02_undisturbed_slow_rotation_B" in seen
    assert not est.saw_trial("broad/09_undisturbed_fast_rotation_with_breaks_B")


@pytest.mark.parametrize("number", BROAD_TEST)
def test_shipped_estimators_never_saw_a_broad_test_trial(number, shared_data):
    """By the estimators' own ``saw_trial`` (what the runner asks), for each trial of broad:test
    present locally; an absent one skips (the metadata test covers it by number)."""
    broad = get_dataset("broad", shared_data)
    names = [n for n in broad.trials("test") if broad.trial_number(n) == number]
    if not names:
        pytest.skip(f"BROAD test trial {number:02d} is not in {broad.path}: its name is unknown here")
    for arch in ARCHS:
        est = get_estimator(arch, **({} if arch == "grucf" else {"device": "cpu"}))
        assert not est.saw_trial(f"broad/{names[0]}"), f"{arch} was trained or validated on broad/{names[0]}"


#: which shipped window models take the derotated accelerometer (--net derotate=1)
DEROTATED = {"modela": True, "modelb": True, "modelc": True}


@pytest.mark.parametrize(("arch", "rate", "derotate", "ahead_s", "ahead_broad"),
                         [(arch, 50.0, DEROTATED[arch], 1.24, 355) for arch in ("modela", "modelb", "modelc")])
def test_shipped_window_models_see_fixed_rate_windows_and_declare_their_look_ahead(arch, rate, derotate, ahead_s,
                                                                                  ahead_broad):
    """docs/learned.md: the shipped Models A, B and C are fed at 50 Hz (100-sample windows = 2 s), with the
    derotated accelerometer where the docs say so; at the default stride 2 they look 51 + 1 input samples
    and the resampling filter's 10 ahead: 1.24 s (355 samples of a 285.714 Hz BROAD trial)."""
    est = get_estimator(arch, device="cpu")
    assert est.metadata["config"]["input_rate"] == rate and est.metadata["config"]["window"] == 100
    assert est.metadata["config"].get("derotate", False) is derotate
    assert est.tags.lookahead_seconds == pytest.approx(ahead_s) and est.tags.lookahead_for(285.714) == ahead_broad


def test_shipped_gru_blends_the_derotated_averages_causally():
    """docs/learned.md: the shipped GRU takes the derotated accelerometer's Butterworth low-passes
    (--net derotate=1 --net avg_order=2) and picks their blend (--net blend=1); it looks at no
    future sample."""
    est = get_estimator("gru", device="cpu")
    cfg = est.metadata["config"]
    assert cfg.get("derotate") is True and cfg.get("blend") is True and not cfg.get("skip", False)
    assert cfg.get("avg_order") == 2
    assert est.tags.causal and est.tags.lookahead_samples == 0
