"""Checkpoint round trip, and clear errors for corrupted, foreign and mismatched files."""
from __future__ import annotations

import pytest
import torch

from imubench.estimators.learned.checkpoint import CheckpointError, load_checkpoint, read_checkpoint, save_checkpoint
from imubench.estimators.learned.networks import build_network


@pytest.fixture()
def saved(tmp_path, tiny):
    torch.manual_seed(0)
    net = build_network("modelc", **tiny["modelc"]).eval()
    meta = {"train_trials": ["synthetic/a"], "val_trials": ["synthetic/b"], "val_incl_deg": 1.5}
    return net, save_checkpoint(tmp_path / "m.pt", net, meta)


def test_round_trip_same_outputs_and_metadata(saved):
    net, path = saved
    net2, meta = load_checkpoint(path, expected_arch="modelc")
    acc = torch.randn(3, 20, 3) + torch.tensor([0, 0, 9.81])
    gyr, fs = torch.randn(3, 20, 3), torch.full((3,), 100.0)
    torch.testing.assert_close(net2(acc, gyr, fs), net(acc, gyr, fs), rtol=0, atol=0)
    assert meta["train_trials"] == ["synthetic/a"] and meta["val_incl_deg"] == 1.5
    assert meta["arch"] == "modelc" and meta["config"] == net.config()
    assert not net2.training


def test_truncated_file(saved, tmp_path):
    _, path = saved
    bad = tmp_path / "truncated.pt"
    bad.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="corrupted or truncated"):
        load_checkpoint(bad)


def test_flipped_bits_in_weights_fail_the_checksum(saved, tmp_path):
    _, path = saved
    obj = torch.load(path, weights_only=True)
    key = next(iter(obj["state_dict"]))
    obj["state_dict"][key].view(-1)[0] += 1.0
    bad = tmp_path / "flipped.pt"
    torch.save(obj, bad)
    with pytest.raises(CheckpointError, match="checksum mismatch"):
        load_checkpoint(bad)


def test_garbage_foreign_and_missing_files(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00not a checkpoint" * 10)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        read_checkpoint(junk)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="not an imubench checkpoint"):
        read_checkpoint(foreign)
    with pytest.raises(CheckpointError, match="not found"):
        read_checkpoint(tmp_path / "absent.pt")


def test_pickled_objects_are_refused(tmp_path):
    class Evil:  # a checkpoint must never execute code on load
        def __reduce__(self):
            return (print, ("pwned",))
    path = tmp_path / "evil.pt"
    torch.save({"format": "imubench-checkpoint", "x": Evil()}, path)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        read_checkpoint(path)


def test_wrong_architecture_and_mismatched_weights(saved, tmp_path, tiny):
    _, path = saved
    with pytest.raises(CheckpointError, match="architecture 'modelc', expected 'modela'"):
        load_checkpoint(path, expected_arch="modela")
    obj = torch.load(path, weights_only=True)
    import json
    meta = json.loads(obj["metadata"])
    meta["config"]["dense"] = 16      # the file's weights are for dense=8
    obj["metadata"] = json.dumps(meta)
    bad = tmp_path / "mismatch.pt"
    torch.save(obj, bad)
    with pytest.raises(CheckpointError, match="do not match"):
        load_checkpoint(bad)
