"""BROAD and RepoIMU on the real files in ../shared/data (skipped with a reason when absent).

Only `test_verify_broad_cli_passes` loads every BROAD trial; the others load a few.
"""
import numpy as np
import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.core import quat as Q
from imubench.datasets import get_dataset, load_dataset
from imubench.datasets.align import consistency

BROAD_TRAIN = {1, 2, 3, 4, 5, 6, 7, 8, 12, 15, 16, 17, 18, 20, 21, 22, 23, 26, 28, 29, 30, 38, 39}
T02 = "02_undisturbed_slow_rotation_B"


def gravity_angle_deg(q, acc):
    """Median angle between the reference's "up" in the sensor frame and the measured specific force."""
    ok = np.isfinite(q[:, 0])
    up = Q.rotate(Q.conj(q[ok]), np.array([0.0, 0.0, 1.0]))
    a = acc[ok] / np.linalg.norm(acc[ok], axis=1, keepdims=True)
    return float(np.degrees(np.median(np.arccos(np.clip(np.sum(up * a, axis=1), -1, 1)))))


@pytest.fixture(scope="module")
def broad(shared_data):
    return get_dataset("broad", shared_data)


@pytest.fixture(scope="module")
def repo(shared_data):
    return get_dataset("repoimu", shared_data)


def test_broad_hdf5_and_mat_copies_of_trial_02_are_identical(broad):
    h = broad.load_trial(T02, "hdf5")
    m = broad.load_trial(T02, "mat")
    assert h.meta["format"] == "hdf5" and m.meta["format"] == "mat"
    for key in ("t", "gyr", "acc", "mag", "quat_ref", "eval_mask"):
        assert np.array_equal(getattr(h, key), getattr(m, key), equal_nan=True), key
    assert h.fs == m.fs == pytest.approx(285.714, abs=1e-3)
    assert h.tags == m.tags == ("undisturbed", "rotation", "slow", "no_breaks")
    assert h.fingerprint() == m.fingerprint()


def test_broad_trial_02_units_frames_and_mask(broad):
    tr = broad.load_trial(T02)
    assert tr.ref_frame == "ENU" and tr.heading_valid and tr.has_mag
    assert tr.n == 53240 and tr.uniform
    missing = ~np.isfinite(tr.quat_ref[:, 0])
    assert missing.sum() == 1706 == tr.meta["reference"]["missing_rows"]
    assert tr.eval_mask.sum() == 32280                      # `movement`
    assert 9.7 < np.median(np.linalg.norm(tr.acc, axis=1)) < 9.9
    assert 40 < np.median(np.linalg.norm(tr.mag, axis=1)) < 60   # µT (Berlin ~50 µT)
    # opt_quat is sensor -> ENU: its body rate matches the gyroscope and its "up" the accelerometer;
    # the conjugate (ENU -> sensor) does not
    good = consistency(tr.t, tr.gyr, tr.acc, tr.quat_ref)
    bad = consistency(tr.t, tr.gyr, tr.acc, Q.conj(tr.quat_ref))
    assert good["rate_rms_rad_s"] < 0.25 < 1.0 < bad["rate_rms_rad_s"]
    assert gravity_angle_deg(tr.quat_ref, tr.acc) < 2.0 < 10.0 < gravity_angle_deg(Q.conj(tr.quat_ref), tr.acc)


def test_broad_splits_follow_table_3(broad):
    s = broad.splits()
    numbers = {n: broad.trial_number(n) for n in broad.trial_names()}
    assert {numbers[n] for n in s["train"]} == BROAD_TRAIN & set(numbers.values())
    assert set(s["train"]).isdisjoint(s["test"]) and set(s["train"]) | set(s["test"]) == set(numbers)
    test = load_dataset("broad:test", data_root=broad.data_root, trials="1*")
    assert {t.name for t in test} == {n for n in s["test"] if n.startswith("1")}
    assert all(numbers[t.name] not in BROAD_TRAIN for t in test)


def test_verify_broad_cli_passes(shared_data):
    """Loads all 24 BROAD trials and checks every file against its published sha256."""
    res = CliRunner().invoke(main, ["datasets", "verify", "broad", "--data-root", str(shared_data)])
    assert res.exit_code == 0, res.output
    assert "24 trials loaded" in res.output


def test_repoimu_tstick_conventions(repo):
    raw = repo.with_options(align_body=False, level=False).load_trial("TStick_Test02_Trial1")
    tr = repo.load_trial("TStick_Test02_Trial1")
    assert tr.fs == 100.0 and tr.uniform and tr.ref_frame == "z-up, arbitrary heading" and not tr.heading_valid
    assert np.allclose(raw.quat_ref[0], [1, 0, 0, 0], atol=1e-4)     # frame = first sample's sensor frame
    # units: gyro in rad/s (matches the reference rate), acc in m/s², mag a.u. scaled to µT
    assert 9.75 < np.median(np.linalg.norm(tr.acc, axis=1)) < 9.86
    assert 45 < np.median(np.linalg.norm(tr.mag, axis=1)) < 55
    # the Vicon quaternion is scalar first, sensor -> reference: the conjugate disagrees with the IMU
    good = consistency(raw.t, raw.gyr, raw.acc, raw.quat_ref)
    conj = consistency(raw.t, raw.gyr, raw.acc, Q.conj(raw.quat_ref))
    assert good["rate_rms_rad_s"] < 0.1 < 0.3 < conj["rate_rms_rad_s"]
    assert gravity_angle_deg(raw.quat_ref, raw.acc) < 3.0 < 30.0 < gravity_angle_deg(Q.conj(raw.quat_ref), raw.acc)
    body = tr.meta["reference"]["body_alignment"]
    assert 2.0 < body["angle_deg"] < 3.5 and body["rms_after_rad_s"] <= body["rms_before_rad_s"]
    assert tr.meta["reference"]["consistency"]["gravity_deg_median"] < 1.5
    assert tr.meta["reference"]["levelling"]["tilt_deg"] < 3.0


def test_repoimu_static_trial_has_no_ground_truth(repo):
    assert "TStick_Test01_Static" not in repo.trial_names()         # not a benchmark trial by default
    tr = repo.with_options(include_static=True).load_trial("TStick_Test01_Static")
    assert np.isnan(tr.quat_ref).all() and not tr.eval_mask.any()
    assert "no_reference" in tr.tags and tr.meta["reference"]["zero_rows"] == tr.n


def test_repoimu_pendulum_duplicates_dropped_and_recorded(repo):
    tr = repo.load_trial("Pendulum_Test03_Trial1_Segment_1")
    c = tr.meta["cleanup"]
    assert c["rows_raw"] == 4199 and c["rows_kept"] == tr.n == 4199 - c["repeated_imu_rows_dropped"]
    assert 150 < c["rate_rows_hz"] < 170 and 45 < c["rate_gyr_hz"] < 55 and 20 < c["rate_acc_hz"] < 30
    assert "not_recommended" in tr.tags and not tr.uniform
    assert abs(tr.fs - c["rate_kept_hz"]) < 0.5
    assert np.all(np.any(np.diff(np.c_[tr.acc, tr.gyr, tr.mag], axis=0) != 0, axis=1))
    # the reference frame was x-up; levelled it agrees with gravity
    assert tr.meta["reference"]["levelling"]["tilt_deg"] > 80
    assert tr.meta["reference"]["consistency"]["gravity_deg_median"] < 3


def test_repoimu_splits_and_verify_findings(repo, shared_data):
    s = repo.splits()
    assert "TStick_Test06_Trial1" in s["train"] and "TStick_Test06_Trial2" in s["test"] and len(s["train"]) == 11
    assert "TStick_Test01_Static" in repo.with_options(include_static=True).splits()["train"]
    assert all(repo.trial_number(n) <= 13 for n in s["train"])
    assert not set(s["pendulum"]) & (set(s["train"]) | set(s["test"]))
    res = CliRunner().invoke(main, ["datasets", "verify", "repoimu", "--data-root", str(shared_data),
                                    "--trials", "TStick_Test05_Trial3,Pendulum_Test03_Trial1_Segment_2,TStick_Test02*"],
                             env={"COLUMNS": "250"})
    assert res.exit_code == 0, res.output
    out = " ".join(res.output.split())
    assert "gyro_clipping" in out and "gyr_x saturates" in out
    assert "repeated imu rows dropped" in out
    assert "4 trials loaded" in out
