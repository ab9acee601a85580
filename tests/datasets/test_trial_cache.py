"""The decoded-trial cache gives back exactly the trial the adapter decodes, and decodes again
whenever anything that made it changed: the files, the index (trials.json), the options, the
code, a package version; it is off for plugin adapters and with IMUBENCH_TRIAL_CACHE=off."""
import mmap
import os
import pickle

import numpy as np
import published_layouts as layouts
import pytest

from imubench.core.atomic import atomic_write_bytes
from imubench.datasets import get_dataset, trialcache
from imubench.datasets.broad import BroadDataset
from imubench.datasets.consistency import annotate

STEM = "07_undisturbed_fast_rotation_B"
FIELDS = ("t", "gyr", "acc", "mag", "quat_ref", "eval_mask")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(trialcache.TRIAL_CACHE_ENV, str(tmp_path / "trial-cache"))
    return tmp_path / "trial-cache"


@pytest.fixture
def broad_root(tmp_path):
    layouts.write_broad(tmp_path / "data" / "broad", STEM, layouts.motion(285.714, 6.0, seed=5), 285.714)
    return tmp_path / "data"


@pytest.fixture
def decodes(monkeypatch):
    """How many times BROAD's adapter decoded a trial from its files."""
    calls = []
    real = BroadDataset.load_trial

    def counted(self, name, fmt=None):
        calls.append(name)
        return real(self, name, fmt)
    monkeypatch.setattr(BroadDataset, "load_trial", counted)
    return calls


def assert_same(a, b):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), f
        assert not y.flags.writeable and y.flags.c_contiguous, f
    for f in ("dataset", "name", "fs", "ref_frame", "heading_valid", "tags", "source", "uniform"):
        assert getattr(a, f) == getattr(b, f), f
    assert pickle.dumps(a.meta) == pickle.dumps(b.meta)
    assert a.fingerprint() == b.fingerprint()


@pytest.mark.parametrize("annotated", [False, True])
def test_a_cached_trial_is_the_decoded_trial(cache, broad_root, decodes, annotated):
    ad = get_dataset("broad", broad_root)
    direct = ad.load_trial(STEM)
    direct = annotate(direct) if annotated else direct
    first = trialcache.cached_trial(get_dataset("broad", broad_root), STEM, annotated)
    again = trialcache.cached_trial(get_dataset("broad", broad_root), STEM, annotated)
    assert decodes == [STEM, STEM]          # the direct load and the first cached one; not the third
    assert_same(direct, first)
    assert_same(direct, again)
    assert ("data_checks" in again.meta) == annotated
    assert len(list(cache.rglob("*.trial"))) == 1


def test_load_dataset_goes_through_the_cache(cache, broad_root, decodes):
    from imubench import load_dataset
    a, = load_dataset("broad", data_root=broad_root)
    b, = load_dataset("broad", data_root=broad_root)
    assert decodes == [STEM]
    assert_same(a, b)


def test_changed_data_is_decoded_again(cache, broad_root, decodes):
    old = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    layouts.write_broad(broad_root / "broad", STEM, layouts.motion(285.714, 6.0, seed=6), 285.714)
    new = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert decodes == [STEM, STEM]
    assert not np.array_equal(old.gyr, new.gyr)
    assert len(list(cache.rglob("*.trial"))) == 1          # the new decode replaced the old entry
    trialcache.cached_trial(get_dataset("broad", broad_root), STEM, annotated=True)
    assert len(list(cache.rglob("*.trial"))) == 2          # one per kind


def test_a_changed_index_file_is_decoded_again(cache, broad_root, decodes):
    """trials.json is no trial file (the data fingerprint ignores it), but it gives the tags."""
    import json
    old = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    path = broad_root / "broad" / "trials.json"
    doc = json.loads(path.read_text())
    doc["trials"][STEM]["groups"] = ["all_trials", "disturbed"]
    path.write_text(json.dumps(doc))
    new = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert decodes == [STEM, STEM]
    assert old.tags != new.tags == ("disturbed",)


def test_options_code_and_packages_are_in_the_key(cache, broad_root, monkeypatch):
    ad = get_dataset("broad", broad_root)
    base = trialcache.trial_key(ad, STEM, False)
    assert trialcache.trial_key(get_dataset("broad", broad_root), STEM, False) == base
    assert trialcache.trial_key(ad, STEM, True) != base
    assert trialcache.trial_key(get_dataset("broad", broad_root, {"format": "mat"}), STEM, False) != base
    monkeypatch.setattr(trialcache, "code_hash", lambda: "0" * 16)
    assert trialcache.trial_key(get_dataset("broad", broad_root), STEM, False) != base
    monkeypatch.undo()
    monkeypatch.setenv(trialcache.TRIAL_CACHE_ENV, str(cache))
    real = trialcache.package_version
    monkeypatch.setattr(trialcache, "package_version", lambda p: "0.0" if p == "h5py" else real(p))
    assert trialcache.trial_key(get_dataset("broad", broad_root), STEM, False) != base


def test_another_data_root_is_another_entry(cache, tmp_path, broad_root):
    """The same bytes under another root: a trial's ``source`` names its own file."""
    other = tmp_path / "copy"
    layouts.write_broad(other / "broad", STEM, layouts.motion(285.714, 6.0, seed=5), 285.714)
    a = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    b = trialcache.cached_trial(get_dataset("broad", other), STEM)
    assert a.source != b.source and str(other) in b.source


def _replace(path, data: bytes) -> None:
    """Put ``data`` at ``path`` as a new file (a loaded trial maps the old one: it must never be
    truncated in place)."""
    atomic_write_bytes(path, data, durable=False)


@pytest.mark.parametrize("damage", ["torn", "no header", "bad span", "plain pickle", "empty"])
def test_an_unreadable_entry_is_decoded_again_and_replaced(cache, broad_root, decodes, damage):
    good = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    entry, = cache.rglob("*.trial")
    raw = entry.read_bytes()
    n = len(trialcache.MAGIC)
    _replace(entry, {"torn": raw[:len(raw) - 100], "no header": raw[n:],
                     "bad span": raw[:n + 8] + (2**62).to_bytes(8, "little") + raw[n + 16:],
                     "plain pickle": pickle.dumps({"key": "k", "trial": good}), "empty": b""}[damage])
    again = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert decodes == [STEM, STEM]
    assert_same(good, again)
    trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert decodes == [STEM, STEM]                           # rewritten whole


def test_an_entry_with_another_key_is_decoded_again(cache, broad_root, decodes):
    good = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    entry, = cache.rglob("*.trial")
    _replace(entry, b"".join(trialcache._encode("another key", good)))
    trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert len(decodes) == 2
    trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert len(decodes) == 2


MMAP = mmap.mmap  # the type (a test replaces the module's function)


def _mapped(arr) -> bool:
    while isinstance(arr, np.ndarray):
        arr = arr.base
    return isinstance(arr, memoryview) and isinstance(arr.obj, MMAP)


def test_a_cached_trial_maps_its_entry(cache, broad_root):
    """The arrays of a trial from the cache are read-only views of the mapped entry, aligned, and
    stay valid when a new decode replaces and deletes that entry."""
    first = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    again = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    for f in FIELDS:
        arr = getattr(again, f)
        assert _mapped(arr) and arr.ctypes.data % 64 == 0 and not arr.flags.writeable, f
        with pytest.raises(ValueError):
            arr.setflags(write=True)
    entry, = cache.rglob("*.trial")
    layouts.write_broad(broad_root / "broad", STEM, layouts.motion(285.714, 6.0, seed=6), 285.714)
    new = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)   # the data changed
    assert not entry.exists() and not np.array_equal(new.gyr, again.gyr)
    assert_same(first, again)


def test_an_entry_that_cannot_be_mapped_is_read(cache, broad_root, decodes, monkeypatch):
    first = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)

    def refuse(*a, **k):
        raise OSError(19, "No such device")
    monkeypatch.setattr(trialcache.mmap, "mmap", refuse)
    again = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert decodes == [STEM] and not _mapped(again.gyr)
    assert_same(first, again)


def test_off_and_unwritable(monkeypatch, tmp_path, broad_root, decodes):
    monkeypatch.setenv(trialcache.TRIAL_CACHE_ENV, "off")
    for _ in range(2):
        trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert len(decodes) == 2
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv(trialcache.TRIAL_CACHE_ENV, str(blocker / "sub"))   # cannot be created
    trial = trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert trial.name == STEM and len(decodes) == 3


def test_default_folder_is_beside_the_result_cache(monkeypatch, tmp_path):
    monkeypatch.delenv(trialcache.TRIAL_CACHE_ENV, raising=False)
    monkeypatch.setenv("IMUBENCH_CACHE", str(tmp_path / "results"))
    assert trialcache.trial_cache_dir() == tmp_path / "trials"


def test_plugin_and_generated_datasets_are_not_cached(cache, tmp_path, broad_root):
    from imubench.datasets.synthetic import SyntheticDataset

    class Mine(BroadDataset):          # defined here, outside the package: its code is not in the key
        name = "mine"

        def subdir(self):
            return "broad"
    trialcache.cached_trial(Mine(broad_root), STEM)
    trialcache.cached_trial(SyntheticDataset(), "static_tilted_100hz")
    assert not cache.exists() or not list(cache.rglob("*.trial"))


def test_files_are_written_whole(cache, broad_root, monkeypatch):
    """Entries appear by rename only: no temporary file is left, a failed write leaves none."""
    def fail(*a, **k):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "fsync", fail)
    trialcache.cached_trial(get_dataset("broad", broad_root), STEM)
    assert not cache.exists() or not [p for p in cache.rglob("*") if p.is_file()]


def test_loading_a_dataset_writes_the_hash_memo_once(cache, broad_root, monkeypatch, tmp_path):
    """The digests of every trial's files go to the memo in one write per load, not one per trial."""
    from imubench import load_dataset
    from imubench.core import codehash
    layouts.write_broad(broad_root / "broad", "08_undisturbed_fast_rotation_with_breaks_A",
                        layouts.motion(285.714, 6.0, seed=7), 285.714)
    monkeypatch.setenv(codehash.HASH_MEMO_ENV, str(tmp_path / "memo"))
    monkeypatch.setattr(codehash, "RACY_NS", -1)               # remember files written just now
    saves = []
    real = codehash.HashMemo.save
    monkeypatch.setattr(codehash.HashMemo, "save", lambda self: saves.append(1) or real(self))
    assert len(load_dataset("broad", data_root=broad_root)) == 2
    assert len(saves) == 1
    monkeypatch.setattr(codehash, "_MEMOS", {})                 # the next process reads the memo file
    ad = get_dataset("broad", broad_root)
    [ad.fingerprint(n) for n in ad.trials()]
    assert codehash.hash_memo().computed == 0                   # stats only, no file hashed again
