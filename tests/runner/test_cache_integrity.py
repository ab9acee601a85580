"""Result-cache integrity (issue 14 §1): an entry carries its key and a checksum; anything that
does not verify is ignored, recomputed and reported once; failures are never served from the
cache; a cache that cannot be written never fails a computed job."""
from __future__ import annotations

import errno
import json
import shutil

import numpy as np
import pytest

import imubench
from imubench.core.metrics import METRICS
from imubench.runner import store
from imubench.runner.store import ResultCache

TRIALS = "static_tilted_100hz,slow_rotation_50hz,fast_rotation_200hz"
COLS = [*METRICS, "n_eval", "heading_offset_deg"]


def run(tmp_path, name, cache, notes=None, **kw):
    return imubench.run(estimators="madgwick", datasets="synthetic", trials=TRIALS, executor="serial",
                        cache_dir=cache, out=tmp_path / name, notice=(notes.append if notes is not None else None),
                        **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A first run filling a cache; returns (cache dir, metrics, entry paths in trial order)."""
    tmp = tmp_path_factory.mktemp("cache-ref")
    cache = tmp / "cache"
    df = run(tmp, "ref", cache)
    entries = sorted(cache.rglob("*.json"))
    assert len(entries) == 3 and not df["cached"].any()
    return cache, df, entries


def _valid_entry(key: str, result: dict) -> str:
    return json.dumps({"imubench_cache": 1, "key": key, "sha256": store._checksum(key, result), "result": result})


def corrupt(path, how: str, other) -> None:
    """Damage the cache entry at ``path`` in one of the ways issue 14 lists."""
    entry = json.loads(path.read_text())
    key, result = entry["key"], entry["result"]
    if how == "hand-edited value":
        entry["result"]["inclination"] = 0.001
        path.write_text(json.dumps(entry))
    elif how == "ok without metrics":
        path.write_text(json.dumps({"status": "ok"}))
    elif how == "ok without metrics, valid checksum":
        path.write_text(_valid_entry(key, {"status": "ok", "error": ""}))
    elif how == "failure with numbers, valid checksum":
        path.write_text(_valid_entry(key, {**result, "status": "failed", "error": "RuntimeError: boom"}))
    elif how == "binary garbage":
        path.write_bytes(b"\xff\xfe\x00garbage\x80")
    elif how == "truncated":
        path.write_text(path.read_text()[:40])
    elif how == "a list":
        path.write_text("[1, 2, 3]")
    elif how == "empty object":
        path.write_text("{}")
    elif how == "a directory":
        path.unlink()
        path.mkdir()
    elif how == "wrong key":
        shutil.copyfile(other, path)
    else:
        raise AssertionError(how)


KINDS = ["hand-edited value", "ok without metrics", "ok without metrics, valid checksum",
         "failure with numbers, valid checksum", "binary garbage", "truncated", "a list", "empty object",
         "a directory", "wrong key"]


@pytest.mark.parametrize("how", KINDS)
def test_a_corrupt_entry_is_ignored_recomputed_and_reported(tmp_path, reference, how):
    ref_cache, ref, entries = reference
    cache = tmp_path / "cache"
    shutil.copytree(ref_cache, cache)
    target = cache / entries[0].relative_to(ref_cache)
    corrupt(target, how, cache / entries[1].relative_to(ref_cache))
    notes: list[str] = []
    df = run(tmp_path, "again", cache, notes)
    assert (df["status"] == "ok").all()
    np.testing.assert_array_equal(df[COLS].to_numpy(), ref[COLS].to_numpy())   # the true numbers
    assert int((~df["cached"]).sum()) == 1 and df["cached"].sum() == 2
    assert notes[0].startswith("1 corrupt cache entry ignored") and str(target) in notes[0]
    if how == "a directory":   # nor can the recomputed result replace it: said once as well
        assert len(notes) == 2 and notes[1].startswith("the result cache cannot be written")
    else:
        assert len(notes) == 1
    manifest = json.loads((tmp_path / "again" / "manifest.json").read_text())
    assert manifest["notes"][:len(notes)] == notes
    if how != "a directory":   # recomputed and rewritten: the next run is served from the cache
        assert run(tmp_path, "third", cache)["cached"].all()


def test_several_corrupt_entries_are_reported_once(tmp_path, reference):
    ref_cache, ref, entries = reference
    cache = tmp_path / "cache"
    shutil.copytree(ref_cache, cache)
    for path, how in zip(entries, ["binary garbage", "a list", "hand-edited value"], strict=True):
        corrupt(cache / path.relative_to(ref_cache), how, None)
    notes: list[str] = []
    with pytest.warns(imubench.runner.api.RunNotice, match="3 corrupt cache entries ignored"):
        df = run(tmp_path, "again", cache)
    np.testing.assert_array_equal(df[COLS].to_numpy(), ref[COLS].to_numpy())
    df = run(tmp_path, "third", cache, notes)
    assert df["cached"].all() and notes == []


def test_entries_carry_key_and_checksum(reference):
    ref_cache, _, entries = reference
    entry = json.loads(entries[0].read_text())
    assert set(entry) == {"imubench_cache", "key", "sha256", "result"} and entries[0].stem == entry["key"]
    assert ResultCache(ref_cache).get(entry["key"])["inclination"] == entry["result"]["inclination"]


def test_failures_are_not_cached(tmp_path):
    from imubench.estimators.base import _REGISTRY, Estimator, EstimatorTags, register_estimator

    @register_estimator("t-boom")
    class Boom(Estimator):
        tags = EstimatorTags(family="baseline")

        def __init__(self):
            pass

        def _estimate(self, s):
            raise RuntimeError("boom")

    try:
        df = imubench.run(estimators="t-boom", datasets="synthetic", trials=TRIALS, executor="serial",
                          cache_dir=tmp_path / "cache", out=tmp_path / "r")
        assert (df["status"] == "failed").all() and not list((tmp_path / "cache").rglob("*.json"))
    finally:
        _REGISTRY.pop("t-boom", None)


def test_a_cache_that_cannot_be_written_never_fails_a_job(tmp_path, monkeypatch, reference):
    """A full cache disk: every job still succeeds, one warning, nothing cached (720 of 780 jobs
    were 'worker lost: OSError' before)."""
    _, ref, _ = reference
    cache = tmp_path / "cache"
    real = store.atomic_write_text

    def full(path, text, durable=True):
        if cache in path.parents:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, text, durable)

    monkeypatch.setattr(store, "atomic_write_text", full)
    notes: list[str] = []
    df = run(tmp_path, "full", cache, notes)
    assert (df["status"] == "ok").all() and not df["cached"].any()
    np.testing.assert_array_equal(df[COLS].to_numpy(), ref[COLS].to_numpy())
    assert len(notes) == 1 and "No space left on device" in notes[0] and "not cached" in notes[0]
    assert "_cache_write_error" not in df.columns
    manifest = json.loads((tmp_path / "full" / "manifest.json").read_text())
    assert manifest["status"] == "complete"
    assert "3 computed result(s) could not be written to the cache" in manifest["notes"]
    monkeypatch.setattr(store, "atomic_write_text", real)
    assert not run(tmp_path, "after", cache)["cached"].any()     # nothing was cached: recomputed


def test_a_cache_that_cannot_be_written_fails_no_job_in_worker_processes(tmp_path, reference):
    """The same in a process pool: the cache directory is a file, so no worker can write an entry."""
    _, ref, _ = reference
    blocked = tmp_path / "not-a-directory"
    blocked.write_text("")
    notes: list[str] = []
    df = imubench.run(estimators="madgwick", datasets="synthetic", trials=TRIALS, executor="process", jobs=2,
                      cache_dir=blocked, out=tmp_path / "pool", notice=notes.append)
    assert (df["status"] == "ok").all() and not df["cached"].any()
    np.testing.assert_array_equal(df[COLS].to_numpy(), ref[COLS].to_numpy())
    assert len(notes) == 1 and "the result cache cannot be written" in notes[0] and str(blocked) in notes[0]
