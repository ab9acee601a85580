"""Training: a tiny overfit below 1°, seeded repeatability, exact resume, GRU path, lr finder, CLI."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from imubench.core.metrics import evaluate
from imubench.estimators.learned.checkpoint import load_checkpoint, read_checkpoint
from imubench.estimators.learned.losses import get_loss
from imubench.estimators.learned.models import GRUEstimator, ModelCEstimator
from imubench.estimators.learned.networks import build_network
from imubench.training.data import TrainingSet, random_synthetic_trials, split_by_trial
from imubench.training.trainer import TrainConfig, train

TRIALS = "slow_rotation_50hz,static_tilted_100hz,slow_rotation_100hz"


def test_tiny_overfit_below_one_degree(short_trial):
    """Model C (small widths) memorises one synthetic trial: inclination RMSE < 1° on it."""
    torch.manual_seed(0)
    net = build_network("modelc", window=20, filters=8, lstm=8, dense=32, noise_std=0.0)
    data = TrainingSet([short_trial])
    acc, gyr, fs, q = data.window_batch(data.window_targets(2), net.window)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    loss_fn, steps = get_loss("qme"), 170
    for step in range(steps):
        for g in opt.param_groups:
            g["lr"] = 1e-2 * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * step / steps)))
        opt.zero_grad()
        loss_fn(net(acc, gyr, fs), q).backward()
        opt.step()
    est = ModelCEstimator.from_network(net, stride=1, device="cpu")
    assert evaluate(short_trial, est.estimate(short_trial))["inclination"] < 1.0


def _cfg(tmp_path, name, **kw):
    base = dict(model="modelb", datasets=["synthetic"], trials=TRIALS, out=str(tmp_path / name), epochs=2,
                batch_size=100, windows_per_epoch=300, stride=5, val_stride=20, progress=False,
                net=dict(lstm=3, dense=8, window=20))
    base.update(kw)
    return TrainConfig(**base)


def test_seeded_runs_repeat_and_resume_is_exact(tmp_path):
    full = train(_cfg(tmp_path, "full"))
    again = train(_cfg(tmp_path, "again"))
    assert [h["train_loss"] for h in full["history"]] == [h["train_loss"] for h in again["history"]]
    train(_cfg(tmp_path, "split", epochs=1))                        # "interrupted" after epoch 1
    resumed = train(_cfg(tmp_path, "split", epochs=2, resume=True))
    assert [h["train_loss"] for h in resumed["history"]] == [h["train_loss"] for h in full["history"]]
    a = read_checkpoint(tmp_path / "full" / "last.pt")["state_dict"]
    b = read_checkpoint(tmp_path / "split" / "last.pt")["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    meta = read_checkpoint(full["best"])["metadata"]
    assert meta["val_trials"] and set(meta["val_trials"]).isdisjoint(meta["train_trials"])
    assert {k.split("/")[1] for k in meta["train_trials"] + meta["val_trials"]} == set(TRIALS.split(","))
    assert meta["window"] == 20 and meta["normalisation"]["acc_scale"] == pytest.approx(1 / 9.81)
    assert meta["code_version"]["imubench"] and np.isfinite(meta["val_incl_deg"])
    log = (tmp_path / "full" / "log.csv").read_text().splitlines()
    assert log[0].startswith("epoch,train_loss,val_incl_deg") and len(log) == 3
    assert (tmp_path / "full" / "curve.png").stat().st_size > 1000


def test_resume_refuses_other_settings(tmp_path):
    train(_cfg(tmp_path, "r", epochs=1))
    with pytest.raises(Exception, match="other settings"):
        train(_cfg(tmp_path, "r", epochs=2, resume=True, lr=0.01))


def test_gru_training_path(tmp_path):
    res = train(_cfg(tmp_path, "gru", model="gru", net=dict(hidden=6, layers=1), epochs=1, seq_len=50,
                     sequences_per_epoch=8, batch_size=4, loss="incl"))
    assert np.isfinite(res["val_incl_deg"])
    net, meta = load_checkpoint(res["best"], expected_arch="gru")
    assert meta["window"] is None and meta["lookahead_samples"] == 0 and meta["input_rate_hz"] is None
    est = GRUEstimator(weights=res["best"], device="cpu")
    assert est.seen_trials() == set(meta["train_trials"]) | set(meta["val_trials"])


def test_derotated_gru_training_with_burn_in(tmp_path):
    """--net derotate=1 --burn-in: each sequence starts with the averages its trial reached before
    it (gru_advance equals the averages' own recursion over the prefix), the flag and time
    constants are in the checkpoint, and the plain GRU refuses --burn-in."""
    from imubench.estimators.learned.averages import derotated_averages
    from imubench.estimators.learned.models import gru_advance
    from imubench.estimators.learned.networks import build_network
    net = build_network("gru", hidden=4, layers=1, derotate=1)
    rng = np.random.default_rng(0)
    acc, gyr, dt = rng.normal(size=(60, 3)) + [0, 0, 9.81], rng.normal(size=(60, 3)), np.full(60, 0.01)
    state = [x[0].double().numpy().copy() for x in net.initial_state(torch.from_numpy(acc[:1]))]
    gru_advance(net, acc[:25], gyr[:25], dt[:25], state)
    gru_advance(net, acc[25:], gyr[25:], dt[25:], state)
    _, last = derotated_averages(acc, gyr, dt, net.taus, np.repeat(acc[:1], len(net.taus), axis=0))
    np.testing.assert_array_equal(state[1], last)
    assert not state[0].any()                                   # the recurrent state stays at zero
    res = train(_cfg(tmp_path, "grud", model="gru", net=dict(hidden=6, layers=1, derotate=1), epochs=1, seq_len=50,
                     sequences_per_epoch=8, batch_size=4, loss="incl", burn_in=True))
    assert np.isfinite(res["val_incl_deg"])
    net2, meta = load_checkpoint(res["best"], expected_arch="gru")
    assert meta["config"]["derotate"] is True and net2.taus == net.taus
    q = GRUEstimator(weights=res["best"], device="cpu").stream().update(acc, gyr, dt)
    assert q.shape == (60, 4) and np.isfinite(q).all()
    with pytest.raises(Exception, match="needs --net derotate=1"):
        train(_cfg(tmp_path, "grup", model="gru", net=dict(hidden=6, layers=1), epochs=1, seq_len=50,
                   sequences_per_epoch=8, batch_size=4, loss="incl", burn_in=True))


def test_gatedcf_training_path(tmp_path):
    res = train(_cfg(tmp_path, "grucf", model="grucf", net=dict(hidden=4), epochs=1, seq_len=40, tbptt=20, warmup=10,
                     init_from_reference=True,
                     sequences_per_epoch=4, batch_size=4, loss="incl"))
    assert np.isfinite(res["val_incl_deg"])
    net, meta = load_checkpoint(res["best"], expected_arch="grucf")
    assert meta["config"]["hidden"] == 4


def test_lr_finder_writes_plot(tmp_path):
    res = train(_cfg(tmp_path, "lr", lr_find=True, windows_per_epoch=2000, batch_size=20))
    assert 0 < res["lr_find"]["suggestion"] < 1.0 and 0 < res["lr_find"]["min_over_10"] < 1.0
    assert (tmp_path / "lr" / "lr_find.png").stat().st_size > 1000
    assert (tmp_path / "lr" / "lr_find.csv").read_text().startswith("lr,smoothed_loss")
    assert not (tmp_path / "lr" / "best.pt").exists()


def test_split_by_trial_and_synthetic_record(synthetic_trials):
    train_t, val_t = split_by_trial(synthetic_trials, 0.2, seed=3)
    assert len(val_t) == 3 and {t.key for t in train_t}.isdisjoint(t.key for t in val_t)
    assert split_by_trial(synthetic_trials, 0.2, seed=3)[1] == val_t
    trials, record = random_synthetic_trials(2, seed=5)
    assert [t.key for t in trials] == ["synthetic-random/rand000", "synthetic-random/rand001"]
    assert record[0]["seed"] and record[0]["fs"] in (50.0, 100.0, 200.0, 285.714)


def test_cli_train_and_errors(tmp_path):
    from imubench.cli import main
    runner = CliRunner()
    out = tmp_path / "cli"
    args = ["train", "--model", "modelC", "--datasets", "synthetic", "--trials", TRIALS, "--epochs", "1",
            "--windows-per-epoch", "200", "--batch-size", "100", "--net", "window=20", "--net", "filters=4",
            "--net", "lstm=3", "--net", "dense=8", "--val-stride", "20", "--quiet", "--out", str(out)]
    res = runner.invoke(main, args)
    assert res.exit_code == 0, res.output
    assert "best validation inclination RMSE" in res.output
    meta = read_checkpoint(out / "best.pt")["metadata"]
    assert meta["config"]["filters"] == 4 and "--net window=20" in meta["training"]["command"]
    bad = runner.invoke(main, args[:-2] + ["--out", str(out), "--resume", "--lr", "0.1"])
    assert bad.exit_code == 2 and "other settings" in bad.output
    unknown = runner.invoke(main, ["train", "--model", "modeld", "--datasets", "synthetic", "--out", str(out)])
    assert unknown.exit_code == 2


def test_burn_in_states_equal_running_the_prefix(tmp_path):
    """--burn-in: a sequence's start state is the state the network reaches over its trial before it."""
    from imubench.datasets.base import load_dataset
    from imubench.training.tasks import SequenceTask
    trials = load_dataset("synthetic", trials="slow_rotation_50hz,rotation_with_breaks_100hz")
    data = TrainingSet(trials)
    torch.manual_seed(1)
    net = build_network("grucf", hidden=5)
    with torch.no_grad():
        net.head.weight.normal_(0, 0.5)
    task = SequenceTask(_cfg(tmp_path, "b", model="grucf", seq_len=30, burn_in=True), data)
    starts = np.array([data.p.offsets[1] + 700, 0, 250, data.p.offsets[1], 251])
    states = task.prefix_states(net, starts)
    for j, s in enumerate(starts):
        t0 = int(data.p.start[s])
        acc, gyr, dt = (torch.from_numpy(getattr(data.p, f)[t0:s + 1]).double()[None] for f in ("acc", "gyr", "dt"))
        with torch.no_grad():
            init = net.double().initial_state(acc[:, 0])
            ref = init if s == t0 else net(acc[:, :s - t0], gyr[:, :s - t0], dt[:, :s - t0])[1]
        for got, want in zip(states, ref, strict=True):
            np.testing.assert_allclose(got[j], want[0].numpy(), rtol=1e-4, atol=1e-5)
        net.float()
    res = train(_cfg(tmp_path, "bi", model="grucf", net=dict(hidden=4), epochs=1, seq_len=40, warmup=5, burn_in=True,
                     sequences_per_epoch=4, batch_size=4, loss="incl"))
    assert np.isfinite(res["val_incl_deg"])
    assert read_checkpoint(res["best"])["metadata"]["training"]["burn_in"] is True
    with pytest.raises(ValueError, match="burn_in"):
        _cfg(tmp_path, "x", model="modelc", burn_in=True)


def test_reproduce_repeats_a_recorded_training(tmp_path):
    """`imubench train --reproduce CKPT` re-runs the recorded options: bit-identical weights, same error."""
    from imubench.cli import main
    from imubench.training.reproduce import recorded_config, reproduce
    first = train(_cfg(tmp_path, "orig", epochs=2))
    cfg = recorded_config(first["best"], tmp_path / "again")
    assert cfg.out == str(tmp_path / "again") and cfg.epochs == 2 and cfg.net == {"lstm": 3, "dense": 8, "window": 20}
    r = reproduce(first["best"], tmp_path / "again")
    assert r["identical_weights"] and r["same_trials"] and r["difference_deg"] == 0.0
    assert r["reproduced_best_epoch"] == r["original_best_epoch"]
    res = CliRunner().invoke(main, ["train", "--reproduce", first["best"], "--out", str(tmp_path / "cli")])
    assert res.exit_code == 0, res.output
    assert "bit-identical" in res.output and "difference +0.0000°" in res.output
    bad = CliRunner().invoke(main, ["train", "--out", str(tmp_path / "x")])
    assert bad.exit_code != 0 and "--reproduce" in bad.output


def test_fingerprint_ignores_options_at_their_default(tmp_path):
    """An option added later with a default leaves the fingerprint (and so --resume) of older runs alone;
    a changed value still changes it."""
    import dataclasses

    @dataclasses.dataclass
    class Later(TrainConfig):
        new_option: float = 0.5

    base = _cfg(tmp_path, "fp")
    later = Later(**dataclasses.asdict(base))
    assert later.fingerprint() == base.fingerprint()
    assert Later(**dataclasses.asdict(base), new_option=0.7).fingerprint() != base.fingerprint()
    assert _cfg(tmp_path, "fp", weight_decay=0.1).fingerprint() != base.fingerprint()
    assert _cfg(tmp_path, "fp", malloc_tuning=False).fingerprint() == base.fingerprint()


def test_log_records_examples_seen_and_cpu_time(tmp_path):
    res = train(_cfg(tmp_path, "seen", epochs=2))
    assert [h["seen"] for h in res["history"]] == [300, 600]          # windows_per_epoch = 300
    assert all(h["cpu_seconds"] > 0 for h in res["history"])
    header = (tmp_path / "seen" / "log.csv").read_text().splitlines()[0].split(",")
    assert header[-2:] == ["seen", "cpu_seconds"]
    gru = train(_cfg(tmp_path, "seen-gru", model="gru", net=dict(hidden=4, layers=1), epochs=1, seq_len=30,
                     sequences_per_epoch=6, batch_size=3, loss="incl"))
    assert gru["history"][0]["seen"] == 6 * 30                        # samples: sequences × seq_len


def test_tune_malloc_keeps_freed_memory():
    """A training step frees its activations; by default glibc hands them back to the kernel and the next
    step faults the pages in again. After tune_malloc they are reused (counts page faults, not time)."""
    import subprocess
    import sys
    if not sys.platform.startswith("linux"):
        pytest.skip("glibc mallopt: Linux only")
    code = ("import resource, sys, torch\n"
            "from imubench.training.memory import tune_malloc\n"
            "ok = tune_malloc() if sys.argv[1] == '1' else True\n"
            "torch.set_num_threads(1)\n"
            "from imubench.estimators.learned.networks import build_network\n"
            "torch.manual_seed(0)\n"
            "net = build_network('modelc', filters=8, lstm=8, dense=16)\n"
            "acc, gyr, fs = torch.randn(200, 100, 3), torch.randn(200, 100, 3), torch.full((200,), 100.0)\n"
            "def step():\n"
            "    net.zero_grad(set_to_none=True)\n"
            "    net(acc, gyr, fs).sum().backward()\n"
            "    torch.ones(1 << 24).sum()\n"    # 64 MiB: above glibc's largest dynamic mmap threshold
            "step()\n"
            "f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
            "for _ in range(5):\n"
            "    step()\n"
            "print(ok, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)\n")
    faults = {}
    for flag in ("0", "1"):
        out = subprocess.run([sys.executable, "-c", code, flag], capture_output=True, text=True,
                             check=True).stdout.split()
        assert out[0] == "True"
        faults[flag] = int(out[1])
    # without: every step maps (and faults in) the 64 MiB block anew, 16 384 pages; measured 5 steps:
    # 101 800-113 200 faults without, 1 100-1 900 with (the network's own faults alone varied from
    # 7 600 to 32 600 without: too close to 4x 2 900 to be a stable test)
    assert faults["1"] * 4 < faults["0"]


def test_fixed_input_rate_trains_and_estimates_on_the_resampled_clock(tmp_path, moving_trial):
    """--net input_rate=50: training windows come from trials resampled to 50 Hz (a 20-sample window
    spans 0.4 s at any sensor rate); the estimator resamples a 100 Hz trial the same way, estimates
    there and slerps back onto the trial's own samples."""
    from imubench.core import quat as Q
    from imubench.estimators.learned.windows import from_resampled, resample_signal
    from imubench.training.data import resample_trial

    res = train(_cfg(tmp_path, "rate", model="modelc",
                     net=dict(window=20, filters=4, lstm=3, dense=8, input_rate=50.0)))
    net, meta = load_checkpoint(res["best"], expected_arch="modelc")
    assert meta["config"]["input_rate"] == 50.0 and np.isfinite(meta["val_incl_deg"])
    assert meta["lookahead_samples"] == 10 and meta["input_rate_hz"] == 50.0   # samples of the 50 Hz input
    half = resample_trial(moving_trial, 50.0)
    assert half.fs == pytest.approx(50.0) and abs(half.n - moving_trial.n / 2) <= 1
    data = TrainingSet([half])
    assert np.all(data.p.fs == pytest.approx(50.0))
    est = ModelCEstimator(weights=res["best"], stride=1, device="cpu")
    q = est.estimate(moving_trial)
    assert q.shape == (moving_trial.n, 4)
    acc, fs = resample_signal(moving_trial.acc, moving_trial.fs, 50.0)
    gyr, _ = resample_signal(moving_trial.gyr, moving_trial.fs, 50.0)
    with torch.no_grad():
        native = ModelCEstimator.from_network(net, stride=1, device="cpu")._windows(net.eval(), acc, gyr, fs)
    expect = Q.remove_heading(from_resampled(native, fs, moving_trial.t))
    assert np.max(np.abs(np.abs(np.sum(q * expect, axis=1)) - 1)) < 1e-9
    # a trial already at the input rate is not resampled
    assert np.allclose(est.estimate(half), Q.remove_heading(
        ModelCEstimator.from_network(net, stride=1, device="cpu")._windows(net, half.acc, half.gyr, half.fs)))


def test_learning_curves_from_logs_and_checkpoints(tmp_path):
    from imubench.training.curves import checkpoint_point, plot_learning_curves, read_curve
    res = train(_cfg(tmp_path, "curve", epochs=2))
    rows = read_curve(tmp_path / "curve" / "log.csv")
    assert [r[0] for r in rows] == [300, 600] and rows[1][2] > rows[0][2] > 0
    assert [r[1] for r in rows] == pytest.approx([h["val_incl_deg"] for h in res["history"]])
    best = read_checkpoint(res["best"])["metadata"]
    assert checkpoint_point(res["best"]) == (best["best_epoch"] * 300, pytest.approx(best["val_incl_deg"]))
    png = plot_learning_curves({"run": tmp_path / "curve" / "log.csv"}, tmp_path / "img" / "c.png",
                               points={"best": res["best"]})
    assert png.stat().st_size > 1000
    log_png = plot_learning_curves({"run": tmp_path / "curve" / "log.csv"}, tmp_path / "img" / "log.png",
                                   points={"best": res["best"]}, log_y=True)
    assert log_png.read_bytes() != png.read_bytes()  # another y axis


def test_rotation_augmentation_is_a_turned_virtual_sensor():
    """rotate_sensor_frame: what a sensor turned by r (s' -> s) would read at the same attitude:
    the earth-frame vertical of every reading and the inclination of the target are preserved in
    the new frame, norms too, the target stays yaw-free, and r = identity changes nothing."""
    from imubench.core import quat as Q
    from imubench.training.tasks import random_rotations, rotate_sensor_frame

    rng = np.random.default_rng(5)
    q = Q.remove_heading(Q.normalize(rng.normal(size=(6, 4))))
    acc = (rng.normal(size=(6, 20, 3)) * 3 + [0, 0, 9.81]).astype(np.float32).astype(float)
    gyr = rng.normal(size=(6, 20, 3)).astype(np.float32).astype(float)
    q = q.astype(np.float32).astype(float)
    fs = torch.full((6,), 50.0)
    batch = (torch.from_numpy(acc).float(), torch.from_numpy(gyr).float(), fs, torch.from_numpy(q).float())
    r = random_rotations(rng, 6, 180.0)
    acc2, gyr2, fs2, q2 = (x.double().numpy() for x in rotate_sensor_frame(batch, r))
    assert np.array_equal(fs2, fs.double().numpy())
    for v, v2 in ((acc, acc2), (gyr, gyr2)):
        up = Q.rotate(q[:, None, :], v)[..., 2]
        up2 = Q.rotate(q2[:, None, :], v2)[..., 2]
        assert np.allclose(up, up2, atol=2e-5) and np.allclose(np.linalg.norm(v, axis=-1), np.linalg.norm(v2, axis=-1),
                                                                 atol=2e-5)
    assert np.allclose(np.abs(np.sum(Q.remove_heading(q2) * q2, axis=-1)), 1.0, atol=1e-6)
    assert not np.allclose(acc2, acc, atol=1e-2)
    same = rotate_sensor_frame(batch, np.tile([1.0, 0.0, 0.0, 0.0], (6, 1)))
    assert all(torch.allclose(a, b, atol=1e-6) for a, b in zip(same, batch, strict=True))
    small = random_rotations(np.random.default_rng(0), 1000, 10.0)
    assert Q.to_axis_angle(small)[1].max() <= np.radians(10.0) + 1e-12


def test_rotation_augmentation_trains_reproducibly_and_is_part_of_the_fingerprint(tmp_path):
    plain, aug = _cfg(tmp_path, "plain"), _cfg(tmp_path, "aug", augment_rotation=90.0)
    assert plain.fingerprint() != aug.fingerprint()
    a, b = train(aug), train(_cfg(tmp_path, "aug2", augment_rotation=90.0))
    assert [h["train_loss"] for h in a["history"]] == [h["train_loss"] for h in b["history"]]
    p = train(plain)
    assert [h["train_loss"] for h in a["history"]] != [h["train_loss"] for h in p["history"]]
    assert read_checkpoint(a["best"])["metadata"]["training"]["augment_rotation"] == 90.0
    with pytest.raises(ValueError, match="burn_in"):
        _cfg(tmp_path, "g", model="grucf", augment_rotation=10.0, burn_in=True)
    with pytest.raises(ValueError, match=r"\[0, 180\]"):
        _cfg(tmp_path, "bad", augment_rotation=200.0)


def test_sequence_augmentation_turns_each_sequence_by_one_rotation(tmp_path):
    """GRU sequences: one rotation per sequence, the same at every sample, so the earth-frame
    vertical of every reading is kept; missing references (zero rows) stay zero; the rotation is
    drawn from the epoch's generator, so augmented GRU runs repeat and differ from plain ones."""
    from imubench.core import quat as Q
    from imubench.training.tasks import random_rotations, turn_sensor

    rng = np.random.default_rng(3)
    q = Q.remove_heading(Q.normalize(rng.normal(size=(4, 30, 4))))
    q[1, 5:9] = 0.0
    acc, gyr = rng.normal(size=(4, 30, 3)) + [0, 0, 9.81], rng.normal(size=(4, 30, 3))
    r = random_rotations(rng, 4, 180.0)
    acc2, gyr2, q2 = (x.double().numpy() for x in turn_sensor(*(torch.from_numpy(x) for x in (acc, gyr, q)), r))
    ok = np.linalg.norm(q, axis=-1) > 0.5
    for v, v2 in ((acc, acc2), (gyr, gyr2)):
        assert np.allclose(Q.rotate(q, v)[..., 2][ok], Q.rotate(q2, v2)[..., 2][ok], atol=1e-4)
    assert np.array_equal(q2[~ok], np.zeros((4, 4)))
    for b in range(4):                                   # one rotation for the whole sequence
        turned = Q.rotate(Q.conj(r[b]), acc[b])
        assert np.allclose(acc2[b], turned, atol=1e-4)

    kw = dict(model="gru", net=dict(hidden=6, layers=1), epochs=2, seq_len=50, sequences_per_epoch=8,
              batch_size=4, loss="incl")
    a = train(_cfg(tmp_path, "ga", augment_rotation=90.0, **kw))
    b = train(_cfg(tmp_path, "gb", augment_rotation=90.0, **kw))
    p = train(_cfg(tmp_path, "gp", **kw))
    assert [h["train_loss"] for h in a["history"]] == [h["train_loss"] for h in b["history"]]
    assert [h["train_loss"] for h in a["history"]] != [h["train_loss"] for h in p["history"]]


def test_derotating_window_model_trains_on_the_windows_its_estimator_feeds(tmp_path, moving_trial):
    """--net derotate=1: the trainer's windows of a trial (window_training_trial + TrainingSet) are
    the estimator's (network_signals + derotate_windows) for the same targets, at the native rate
    and resampled; the flag is in the checkpoint, changes the estimates, and a string is refused."""
    from imubench.estimators.learned.windows import derotate_windows, network_signals, window_indices
    from imubench.training.data import window_training_trial

    for rate in (0.0, 50.0):
        tr, frame = window_training_trial(moving_trial, rate, True)
        data = TrainingSet([tr], [frame])
        targets = data.window_targets(7)
        acc_t = data.window_batch(targets, 20)[0].numpy()
        a, _, fs, fr = network_signals(moving_trial.acc, moving_trial.gyr, moving_trial.fs,
                                       moving_trial.sensors().dt, rate, True)
        assert fs == pytest.approx(tr.fs) and len(a) == tr.n
        acc_e = derotate_windows(a[window_indices(len(a), 20, targets)], fr[targets])
        assert np.max(np.abs(acc_t - acc_e)) < 1e-4
    res = train(_cfg(tmp_path, "derot", model="modelc", net=dict(window=20, filters=4, lstm=3, dense=8, derotate=1)))
    net, meta = load_checkpoint(res["best"], expected_arch="modelc")
    assert net.derotate is True and meta["config"]["derotate"] is True and np.isfinite(meta["val_incl_deg"])
    q = ModelCEstimator(weights=res["best"], stride=1, device="cpu").estimate(moving_trial)
    net.derotate = False
    raw = ModelCEstimator.from_network(net, stride=1, device="cpu").estimate(moving_trial)
    assert np.max(1 - np.abs(np.sum(q * raw, axis=1))) > 1e-5   # about 1° here
    with pytest.raises(ValueError, match="derotate must be 0 or 1"):
        build_network("modelc", window=20, derotate="false")


def test_train_dataset_options_reach_the_adapter(tmp_path, shared_data):
    """``--dataset-option euroc.subtract_bias=true`` trains on the debiased EuRoC signals (the
    adapter's option, recorded in the config and its fingerprint); options for a dataset that is not
    trained on are refused."""
    from imubench.training.trainer import _load_trials

    if not (shared_data / "euroc").is_dir():
        pytest.skip(f"EuRoC not found under {shared_data}: real-data test skipped")
    kw = dict(model="modelc", datasets=["euroc"], out=str(tmp_path / "e"), data_root=str(shared_data))
    raw, debiased = _load_trials(TrainConfig(**kw)), _load_trials(
        TrainConfig(**kw, dataset_options={"euroc": {"subtract_bias": True}}))
    assert [t.meta["bias_subtracted"] for t in raw] == [False] * len(raw)
    assert [t.meta["bias_subtracted"] for t in debiased] == [True] * len(raw)
    assert np.max(np.abs(raw[0].gyr - debiased[0].gyr)) > 1e-3
    assert TrainConfig(**kw).fingerprint() != TrainConfig(**kw, dataset_options={"euroc": {"subtract_bias": True}}
                                                         ).fingerprint()
    with pytest.raises(ValueError, match="not trained on: broad"):
        _load_trials(TrainConfig(**kw, dataset_options={"broad": {"format": "mat"}}))
    from imubench.cli import main
    res = CliRunner().invoke(main, ["train", "--model", "modelc", "--datasets", "euroc", "--data-root",
                                    str(shared_data), "--dataset-option", "euroc.nonsense=1",
                                    "--out", str(tmp_path / "c")])
    assert res.exit_code == 2 and "nonsense" in res.output
