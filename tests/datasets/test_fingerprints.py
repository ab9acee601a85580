"""A trial's fingerprint is its data's: the files' names and bytes and the adapter's options (the
synthetic trials: spec and seed; a transformed trial: the chain). No code goes in, so editing an
adapter, the readers or the generator leaves it unchanged and a changed fingerprint means changed data."""
import inspect

import published_layouts as layouts
import pytest

from imubench.datasets import get_dataset
from imubench.datasets.broad import BroadDataset
from imubench.datasets.synthetic import SyntheticDataset
from imubench.runner.api import _fingerprints
from imubench.runner.plan import plan_jobs

STEM = "07_undisturbed_fast_rotation_B"


@pytest.fixture
def broad_root(tmp_path):
    layouts.write_broad(tmp_path / "broad", STEM, layouts.motion(285.714, 6.0, seed=5), 285.714)
    return tmp_path


@pytest.fixture
def no_source(monkeypatch):
    """Reading any source code while fingerprinting is an error."""
    def refuse(obj, *a, **k):
        raise AssertionError(f"fingerprint read the source of {obj!r}")
    monkeypatch.setattr(inspect, "getsource", refuse)


def test_fingerprints_read_no_code(broad_root, no_source):
    layouts.write_ridi(broad_root / "ridi", "hang_leg2", layouts.motion(200.0, 3.0, seed=6))
    assert len(get_dataset("broad", broad_root).fingerprint(STEM)) == 64
    assert len(get_dataset("ridi", broad_root).fingerprint("hang_leg2")) == 64
    assert len(SyntheticDataset().fingerprint("combined_100hz")) == 64
    plain, resampled = (_fingerprints(plan_jobs(["gyro"], ["synthetic"], "combined_100hz", transforms=t))
                        for t in (None, [("rate=50",)]))
    assert plain["synthetic/combined_100hz"] == SyntheticDataset().fingerprint("combined_100hz")
    (key,) = resampled
    assert resampled[key] != plain["synthetic/combined_100hz"]   # the chain is part of the data


class EditedBroad(BroadDataset):
    """The BROAD adapter with other code (a different module and class source), same data."""

    def subdir(self) -> str:
        return super().subdir()


def test_other_adapter_code_same_data_same_fingerprint(broad_root):
    stock = get_dataset("broad", broad_root).fingerprint(STEM)
    assert EditedBroad(broad_root).fingerprint(STEM) == stock


def test_changed_options_change_the_fingerprint(tmp_path):
    m = layouts.motion(200.0, 3.0, seed=7)
    layouts.write_imu0(tmp_path / "euroc" / "V1_02_medium", m)
    layouts.write_euroc_gt(tmp_path / "euroc" / "V1_02_medium", m)
    ds = get_dataset("euroc", tmp_path)
    before = ds.fingerprint("V1_02_medium")
    assert ds.with_options(subtract_bias=True).fingerprint("V1_02_medium") != before
    assert ds.with_options(subtract_bias=False).fingerprint("V1_02_medium") == before


def test_changed_bytes_change_the_fingerprint(broad_root):
    ds = get_dataset("broad", broad_root)
    before = ds.fingerprint(STEM)
    path = ds.trial_files(STEM)[0]
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    assert get_dataset("broad", broad_root).fingerprint(STEM) != before
