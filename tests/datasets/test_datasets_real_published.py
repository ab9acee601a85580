"""OxIOD and EuRoC on the authors' published files in ../shared/data (skipped with a reason when
absent): OxIOD handheld/data1 imu2, imu4 and trolley/data2 imu1, imu3; EuRoC V1_02_medium and
V2_01_easy."""
import numpy as np
import pytest

from imubench.core import quat as Q
from imubench.core.metrics import error_angles, rmse_deg
from imubench.datasets import get_dataset
from imubench.estimators import get_estimator

OXIOD = ("handheld_data1_imu2", "handheld_data1_imu4", "trolley_data2_imu1", "trolley_data2_imu3")
#: Vicon samples masked as jumps the gyroscope does not show, per file (measured)
OXIOD_OUTLIERS = {"handheld_data1_imu2": 50, "handheld_data1_imu4": 74, "trolley_data2_imu1": 9,
                  "trolley_data2_imu3": 2}


def _dataset(shared_data, name, folder):
    if not (shared_data / folder).is_dir():
        pytest.skip(f"{shared_data / folder} not found: real {name} files absent, test skipped")
    return get_dataset(name, shared_data)


@pytest.fixture(scope="module")
def oxiod(shared_data):
    return _dataset(shared_data, "oxiod", "oxiod")


@pytest.fixture(scope="module")
def euroc(shared_data):
    return _dataset(shared_data, "euroc", "euroc")


@pytest.fixture(scope="module")
def oxiod_trials(oxiod):
    return {n: oxiod.load_trial(n) for n in OXIOD}


def test_oxiod_published_layout_and_conventions(oxiod, oxiod_trials):
    assert oxiod.trial_names() == sorted(OXIOD)
    syn = oxiod.path / "trolley" / "data2" / "syn"
    # trolley/data2 holds its ground truth in viK.csv like every folder (no hand*.csv)
    assert sorted(p.name for p in syn.iterdir()) == ["imu1.csv", "imu3.csv", "vi1.csv", "vi3.csv"]
    for name, tr in oxiod_trials.items():
        assert tr.fs == 100.0 and tr.ref_frame == "z-up, arbitrary heading" and tr.has_mag
        # −(gravity + user_acc)·g is specific force: 1 g at rest, "up" agrees with the aligned reference
        assert 9.6 < np.median(np.linalg.norm(tr.acc, axis=1)) < 10.0, name
        c = tr.meta["reference"]["consistency"]
        assert c["gravity_deg_median"] < 5.0 and c["rate_span_samples"] == 10, name
        # over 0.1 s the aligned Vicon rate follows the gyroscope (one-sample rates: 0.5-0.7 rad/s apart)
        assert c["rate_rms_rad_s"] < 0.25 and c["rate_rms_rad_s"] < 0.5 * c["gyro_rms_rad_s"], (name, c)
        assert not c["misalignment_deg"] > 0.3, (name, c)        # NaN on the trolley: one-axis motion


def test_oxiod_vicon_jumps_are_masked(oxiod, oxiod_trials):
    raw = oxiod.with_options(mask_outliers=False, align_body=False)
    for name, tr in oxiod_trials.items():
        out = tr.meta["reference"]["outliers"]
        assert out["outlier_samples"] == OXIOD_OUTLIERS[name] and out["unresolved_jumps"] == 0, (name, out)
        assert np.isnan(tr.quat_ref[:, 0]).sum() == out["outlier_samples"] + tr.meta["reference"]["missing_rows"]
        q = raw.load_trial(name).quat_ref
        step = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(q[:-1] * q[1:], axis=1)), 0, 1)))
        kept = np.isfinite(tr.quat_ref[:-1, 0]) & np.isfinite(tr.quat_ref[1:, 0])
        assert step[kept].max() < 6.0 < 170.0 < step.max() or name == "trolley_data2_imu3", name
    assert max(t.meta["reference"]["outliers"]["largest_jump_deg"] for t in oxiod_trials.values()) > 170


def test_oxiod_robust_alignment_agrees_across_sessions(oxiod_trials):
    """One phone holder convention: ~170-176° about z and ~2° of tilt in all four files (the
    one-sample, least-squares fit spread −147° … +9° about z with up to 10° of tilt)."""
    for name, tr in oxiod_trials.items():
        b = tr.meta["reference"]["body_alignment"]
        assert -177.0 < b["about_z_deg"] < -168.0 and 1.7 < b["tilt_deg"] < 2.5, (name, b)
        assert b["rms_after_rad_s"] < 0.1 and abs(b["lag_samples"]) < 25, (name, b)      # not at the search edge
    offsets = {n: tr.meta["reference"]["body_alignment"]["time_offset_s"] for n, tr in oxiod_trials.items()}
    assert offsets["handheld_data1_imu4"] == pytest.approx(-0.051, abs=0.005)         # a 5-sample pairing offset


def test_euroc_ground_truth_biases_recorded_and_subtracted(euroc):
    for name in ("V1_02_medium", "V2_01_easy"):
        tr = euroc.load_trial(name)
        bias = tr.meta["reference"]["imu_bias"]
        bw = np.array(bias["b_w_RS_S_mean_rad_s"])
        assert 0.06 < np.linalg.norm(bw) < 0.1 and len(bias["b_a_RS_S_mean_m_s2"]) == 3      # ADIS16448 ~0.08 rad/s
        sub = euroc.with_options(subtract_bias=True).load_trial(name)
        assert sub.meta["bias_subtracted"] and not tr.meta["bias_subtracted"]
        inside = np.isfinite(tr.quat_ref[:, 0])
        assert np.allclose((tr.gyr - sub.gyr)[inside].mean(axis=0), bw, atol=0.003)
        raw_c, deb_c = tr.meta["reference"]["consistency_raw"], tr.meta["reference"]["consistency"]
        # the rate-based "misalignment" of the raw gyroscope is its bias; debiased it vanishes
        assert raw_c["misalignment_deg"] > 0.5 > 0.3 > deb_c["misalignment_deg"], name
        assert deb_c["rate_rms_rad_s"] < raw_c["rate_rms_rad_s"]
        assert np.allclose(Q.normalize(sub.quat_ref[inside]), tr.quat_ref[inside])
        # VQF 6D: the ADIS16448's ~0.08 rad/s bias dominates its inclination error (measured: V1_02
        # 5.44° -> 1.38°, V2_01 5.69° -> 0.71°)
        err = {}
        for label, trial in (("raw", tr), ("debiased", sub)):
            e = error_angles(get_estimator("vqf").estimate(trial), trial.quat_ref)["inclination"]
            err[label] = rmse_deg(e, trial.eval_mask)
        assert err["raw"] > 4.0 > 2.0 > err["debiased"], (name, err)
