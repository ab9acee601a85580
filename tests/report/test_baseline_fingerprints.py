"""`imubench check` compares data fingerprints: a changed one means changed data; fingerprints of
an older scheme (which hashed adapter code) are not compared; the committed baseline's fingerprints
are those of today's data."""
import json
from pathlib import Path

import pytest

from imubench.datasets import get_dataset
from imubench.datasets.base import FINGERPRINT_SCHEME
from imubench.report.baseline import check_run, make_baseline

BASELINE = Path(__file__).resolve().parents[2] / "results" / "baseline.json"


def test_changed_data_fingerprint_is_a_note_naming_the_data(metrics):
    base = make_baseline(metrics)
    assert base["fingerprint_scheme"] == FINGERPRINT_SCHEME
    assert not [n for n in check_run(metrics, base).notes if "fingerprint" in n]
    trial = sorted(base["datasets"]["synthetic"]["trials"])[0]
    base["datasets"]["synthetic"]["trials"][trial] = "0" * 64
    (note,) = [n for n in check_run(metrics, base).notes if "fingerprint" in n]
    assert note.startswith("synthetic: 1 trial(s)") and "files or the adapter's options changed" in note
    assert trial in note


def test_older_scheme_fingerprints_are_not_compared(metrics):
    base = make_baseline(metrics)
    del base["fingerprint_scheme"]       # a baseline written before scheme 2
    for ds in base["datasets"].values():
        ds["trials"] = dict.fromkeys(ds["trials"], "f" * 64)
    notes = [n for n in check_run(metrics, base).notes if "fingerprint" in n]
    assert notes == [f"the baseline's trial fingerprints are of scheme 1 (this imubench writes "
                     f"{FINGERPRINT_SCHEME}: data only): not compared; `--update` records new ones"]


def _stale(ds, adapter):
    base = json.loads(BASELINE.read_text())
    assert base["fingerprint_scheme"] == FINGERPRINT_SCHEME
    trials = base["datasets"][ds]["trials"]
    assert trials
    return [t for t, fp in trials.items() if adapter.fingerprint(t) != fp]


def test_committed_baseline_fingerprints_match_the_synthetic_trials():
    assert _stale("synthetic", get_dataset("synthetic")) == []


def test_committed_baseline_fingerprints_match_the_broad_data(shared_data):
    adapter = get_dataset("broad", shared_data)
    if not adapter.is_present():
        pytest.skip(f"BROAD not found under {shared_data}")
    assert _stale("broad", adapter) == []
