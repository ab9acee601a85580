"""Each adapter on fixture files written in its dataset's published layout from synthetic motion:
the recovered trial must match the synthetic truth (time, units, frames, quaternion order)."""

import json

import numpy as np
import published_layouts as layouts
import pytest

from imubench.core import quat as Q
from imubench.core.metrics import error_angles
from imubench.datasets import get_dataset
from imubench.datasets.align import estimate_body_alignment, kabsch


def angle_deg(a, b):
    """Per-row rotation angle between quaternion arrays (deg), NaN where either is NaN."""
    d = np.abs(np.sum(a * b, axis=1))
    return np.degrees(2 * np.arccos(np.clip(d, 0, 1)))


@pytest.fixture(scope="module")
def m100():
    return layouts.motion(100.0, 25.0, seed=3)


# -- alignment maths ------------------------------------------------------------------------------------
def test_kabsch_recovers_a_known_rotation():
    rng = np.random.default_rng(0)
    R = Q.to_matrix(layouts.rotation((1, 2, 3), 37.0))
    a = rng.normal(size=(50, 3))
    assert np.allclose(kabsch(a, a @ R.T), R, atol=1e-12)


def test_body_alignment_from_rates_and_refusal_for_one_axis_motion(m100):
    b = layouts.rotation((0.3, -1, 0.2), 12.0)
    seen = layouts.in_body(m100, b)             # sensor rotated by b relative to the reference body
    qb, rec = estimate_body_alignment(seen.t, seen.gyr, m100.q)
    assert angle_deg(qb[None], b[None])[0] < 0.05 and abs(rec["angle_deg"] - 12.0) < 0.05
    one_axis = np.zeros_like(m100.gyr)
    one_axis[:, 2] = np.sin(m100.t)
    q1 = Q.integrate_gyro(Q.identity(), one_axis, 0.01)
    qb, rec = estimate_body_alignment(m100.t, one_axis, q1)
    assert qb is None and "one axis" in rec["skipped"]


# -- BROAD --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["hdf5", "mat", "mat73"])
def test_broad_fixture_all_formats(tmp_path, fmt):
    m = layouts.motion(285.714, 12.0, seed=5)
    layouts.write_broad(tmp_path / "broad", "07_undisturbed_fast_rotation_B", m, 285.714, fmt)
    tr = get_dataset("broad", tmp_path).load_trial("07_undisturbed_fast_rotation_B")
    assert tr.fs == pytest.approx(285.714) and tr.ref_frame == "ENU" and tr.heading_valid
    assert np.allclose(tr.gyr, m.gyr) and np.allclose(tr.acc, m.acc) and np.allclose(tr.mag, m.mag)
    assert np.isnan(tr.quat_ref[100:130]).all() and np.allclose(np.delete(tr.quat_ref, range(100, 130), 0),
                                                                np.delete(m.q, range(100, 130), 0))
    assert np.array_equal(tr.eval_mask, m.t >= 5.0) and tr.tags == ("undisturbed", "rotation", "slow")
    assert tr.meta["paper_number"] == 7


# -- RepoIMU --------------------------------------------------------------------------------------------------
def test_repoimu_tstick_fixture_recovers_truth_up_to_heading(tmp_path, m100):
    b = layouts.rotation((1, 0.1, -0.2), 2.7)                   # IMU -> marker, like the real rig
    layouts.write_repoimu_tstick(tmp_path / "repoimu", "TStick_Test08_Trial1", m100, b)
    ds = get_dataset("repoimu", tmp_path)
    tr = ds.load_trial("TStick_Test08_Trial1")
    assert tr.fs == 100.0 and np.allclose(tr.t, m100.t + 0.01) and tr.ref_frame == "z-up, arbitrary heading"
    assert np.allclose(tr.gyr, m100.gyr, atol=1e-6) and np.allclose(tr.mag, m100.mag, rtol=1e-5)
    rec = tr.meta["reference"]["body_alignment"]
    assert rec["source"] == "this trial's angular rates" and abs(rec["angle_deg"] - 2.7) < 0.05
    err = error_angles(tr.quat_ref, m100.q)
    assert np.nanmax(np.degrees(err["inclination"])) < 0.1          # attitude exact
    head = np.degrees(err["heading"])
    assert np.nanmax(head) - np.nanmin(head) < 0.1                   # heading: one constant offset
    assert ds.trial_number("TStick_Test08_Trial1") == 18
    # without body alignment the 2.7° misalignment stays in the reference
    raw = ds.with_options(align_body=False).load_trial("TStick_Test08_Trial1")
    assert np.nanmax(np.degrees(error_angles(raw.quat_ref, m100.q)["inclination"])) > 1.5


def test_repoimu_static_and_pendulum_fixtures(tmp_path, m100):
    layouts.write_repoimu_tstick(tmp_path / "repoimu", "TStick_Test01_Static", m100, Q.identity(), static=True)
    m = layouts.motion(150.0, 12.0, seed=4)
    rng = np.random.default_rng(4)                          # sensor noise: every IMU refresh is new data
    m.gyr, m.acc = m.gyr + rng.normal(0, 1e-3, m.gyr.shape), m.acc + rng.normal(0, 1e-2, m.acc.shape)
    path, unique = layouts.write_repoimu_pendulum(tmp_path / "repoimu", "Pendulum_Test03_Trial1_Segment_1", m, hold=3)
    ds = get_dataset("repoimu", tmp_path)
    assert ds.trial_names() == ["Pendulum_Test03_Trial1_Segment_1"]
    ds = ds.with_options(include_static=True)
    assert ds.trial_names() == ["TStick_Test01_Static", "Pendulum_Test03_Trial1_Segment_1"]
    st = ds.load_trial("TStick_Test01_Static")
    assert np.isnan(st.quat_ref).all() and not st.eval_mask.any() and "no_reference" in st.tags
    p = ds.load_trial("Pendulum_Test03_Trial1_Segment_1")
    c = p.meta["cleanup"]
    assert p.n == unique == c["rows_kept"] and c["repeated_imu_rows_dropped"] == m.n - unique
    assert c["rate_rows_hz"] == pytest.approx(150.0, rel=1e-3) and c["rate_gyr_hz"] == pytest.approx(50.0, rel=0.01)
    assert np.allclose(p.t, m.t[::3]) and np.allclose(p.gyr, m.gyr[::3], atol=1e-6)
    assert "not_recommended" in p.tags
    err = error_angles(p.quat_ref, m.q[::3])
    assert np.nanmax(np.degrees(err["inclination"])) < 0.1


# -- Sassari --------------------------------------------------------------------------------------------------
def test_sassari_fixture_aligns_every_unit(tmp_path, m100):
    _, units = layouts.write_sassari(tmp_path / "sassari", "medium_v4", m100)
    ds = get_dataset("sassari", tmp_path)
    assert ds.trial_names() == [f"medium_v4_{u}" for u in layouts.SASSARI_UNITS]
    for u, truth in units.items():
        tr = ds.load_trial(f"medium_v4_{u}")
        assert tr.fs == 100.0 and np.allclose(tr.t, m100.t)
        assert np.allclose(tr.gyr, truth.gyr) and np.allclose(tr.mag, truth.mag)
        assert np.nanmax(angle_deg(tr.quat_ref, truth.q)) < 0.05, u
        assert np.isnan(tr.quat_ref[50:60]).all() and not tr.eval_mask[50:60].any()
        assert tr.meta["vendor"] and "a.u." in tr.meta["mag_units"]
    assert ds.trial_number("medium_v4_SH1") == 3                  # only one file: medium is first


def test_sassari_rotation_windows_as_segments(tmp_path, m100):
    _, units = layouts.write_sassari(tmp_path / "sassari", "slow_v4", m100)
    n = m100.n
    full = get_dataset("sassari", tmp_path).load_trial("slow_v4_XS1")
    seg = full.meta["segments"]
    assert list(seg) == ["indz", "indx", "indy", "indarb"]
    assert seg["indz"] == {"window": "first single-axis rotation", "start": 0, "stop": n // 4, "t_start_s": 0.0,
                           "t_stop_s": n // 4 / 100.0, "samples_listed": 2}
    assert seg["indarb"]["window"] == "3D rotation" and seg["indarb"]["stop"] == n
    ds = get_dataset("sassari", tmp_path).with_options(segments=True)
    names = ds.trial_names()
    assert len(names) == 6 * 5 and names[:5] == ["slow_v4_AP1", "slow_v4_AP1_indarb", "slow_v4_AP1_indx",
                                                 "slow_v4_AP1_indy", "slow_v4_AP1_indz"]
    tr = ds.load_trial("slow_v4_XS1_indx")
    inside = np.zeros(n, bool)
    inside[n // 4 - 1:n // 2] = True                                   # MATLAB rows n/4 .. n/2
    assert np.array_equal(tr.eval_mask, inside & full.eval_mask) and tr.tags[-2:] == ("segment", "indx")
    assert np.array_equal(tr.quat_ref, full.quat_ref, equal_nan=True) and np.array_equal(tr.gyr, full.gyr)
    assert ds.trial_number("slow_v4_XS1_indx") == ds.trial_number("slow_v4_XS1") == 5
    assert set(ds.splits()["train"]) >= {"slow_v4_XS1", "slow_v4_XS1_indx"}


def test_sassari_window_that_is_not_sample_indices_is_an_error_naming_it(tmp_path, m100):
    import scipy.io
    path, _ = layouts.write_sassari(tmp_path / "sassari", "fast_v4", m100)
    mat = scipy.io.loadmat(path)
    mat["indy"] = np.array([[0.5, 12.25]])                             # seconds, not indices
    scipy.io.savemat(path, {k: v for k, v in mat.items() if not k.startswith("__")})
    ds = get_dataset("sassari", tmp_path).with_options(segments=True)
    assert "not sample indices" in ds.load_trial("fast_v4_AP1").meta["segments"]["indy"]["error"]
    with pytest.raises(ValueError, match=r"fast_v4\.mat: field 'indy': not sample indices 1\.\.2500"):
        ds.load_trial("fast_v4_AP1_indy")


# -- OxIOD ------------------------------------------------------------------------------------------------------
def test_oxiod_fixture_units_quaternion_order_and_alignment(tmp_path, m100):
    b = layouts.rotation((0.05, 0.02, 1.0), 178.0)                      # Vicon object ~180° from the phone
    layouts.write_oxiod(tmp_path / "oxiod", "slow walking", "data2", 3, m100, b)
    layouts.write_oxiod(tmp_path / "oxiod", "large scale", "floor1", 1, m100, b)          # not indexed
    ds = get_dataset("oxiod", tmp_path)
    assert ds.trial_names() == ["slow_walking_data2_imu3"]
    tr = ds.load_trial("slow_walking_data2_imu3")
    assert tr.fs == 100.0 and np.allclose(tr.t, np.arange(m100.n) / 100.0)
    assert np.allclose(tr.acc, m100.acc, atol=1e-6)                # −(gravity + user_acc)·g
    assert np.allclose(tr.gyr, m100.gyr) and np.allclose(tr.mag, m100.mag)
    assert np.nanmax(angle_deg(tr.quat_ref, m100.q)) < 0.05
    assert abs(tr.meta["reference"]["body_alignment"]["angle_deg"] - 178.0) < 0.05
    assert "1 distinct values" in tr.meta["time"]


def test_oxiod_fixture_vicon_jumps_are_masked_and_the_pairing_lag_is_found(tmp_path, m100):
    b = layouts.rotation((0.02, 0.03, 1.0), -172.0)
    glitches = {800: (1, layouts.rotation((1, 0, 0), 179.0)), 1200: (4, layouts.rotation((0, 1, 0), 40.0)),
                1800: (1, layouts.rotation((0, 0, 1), 8.0))}
    layouts.write_oxiod(tmp_path / "oxiod", "handheld", "data1", 2, m100, b, glitches=glitches, lag=3)
    ds = get_dataset("oxiod", tmp_path)
    tr = ds.load_trial("handheld_data1_imu2")
    out = tr.meta["reference"]["outliers"]
    assert out["outlier_samples"] == 6 and out["jumps"] == 3 and out["unresolved_jumps"] == 0
    assert 175.0 < out["largest_jump_deg"] < 180.0
    bad = np.zeros(tr.n, bool)
    bad[[800, 1200, 1201, 1202, 1203, 1800]] = True
    assert np.array_equal(~np.isfinite(tr.quat_ref[:, 0]), bad) and not tr.eval_mask[bad].any()
    rec = tr.meta["reference"]["body_alignment"]
    # the Vicon rows lead by 3 samples; the synthetic gyro sample is the rate half a sample earlier
    assert rec["lag_samples"] in (-3, -4) and rec["time_offset_s"] == pytest.approx(0.035, abs=1e-3)
    assert abs(rec["angle_deg"] - 172.0) < 0.1 and rec["span"] == 10 and rec["loss"] == "huber"
    truth = np.concatenate([m100.q[3:], np.repeat(m100.q[-1:], 3, axis=0)])       # the Vicon rows' pose
    assert np.nanmax(angle_deg(tr.quat_ref, truth)) < 0.1
    kept = ds.with_options(mask_outliers=False).load_trial("handheld_data1_imu2")
    assert "outliers" not in kept.meta["reference"] and angle_deg(kept.quat_ref[800:801], truth[800:801])[0] > 170


# -- RIDI --------------------------------------------------------------------------------------------------------
def test_ridi_fixture_time_in_ns_and_tango_reference(tmp_path):
    m = layouts.motion(200.0, 15.0, seed=6)
    layouts.write_ridi(tmp_path / "ridi", "hang_leg2", m)
    layouts.write_ridi(tmp_path / "ridi", "dan_body1", m, magnet=False)
    ds = get_dataset("ridi", tmp_path)
    assert ds.trial_names() == ["dan_body1", "hang_leg2"]
    tr = ds.load_trial("hang_leg2")
    assert np.allclose(tr.t, m.t, atol=1e-6) and tr.fs == pytest.approx(200.0, rel=1e-6)
    assert np.allclose(tr.gyr, m.gyr) and np.allclose(tr.acc, m.acc) and np.allclose(tr.mag, m.mag)
    assert np.nanmax(angle_deg(tr.quat_ref, m.q)) < 1e-4 and tr.tags == ("hang", "leg")
    assert tr.meta["reference"]["consistency"]["gravity_deg_median"] < 0.01
    assert ds.load_trial("dan_body1").mag is None


# -- RoNIN ---------------------------------------------------------------------------------------------------------
def test_ronin_fixture_marks_reference_as_not_independent(tmp_path):
    m = layouts.motion(200.0, 10.0, seed=7)
    layouts.write_ronin(tmp_path / "ronin", "unseen_subjects_test_set", "a043_2", m, start_frame=150)
    layouts.write_ronin(tmp_path / "ronin", "train_dataset_1", "a000_1", m)
    ds = get_dataset("ronin", tmp_path)
    assert ds.trial_names() == ["a000_1", "a043_2"]
    tr = ds.load_trial("a043_2")
    assert np.allclose(tr.t, m.t) and np.allclose(tr.mag, m.mag)
    assert not tr.eval_mask[:150].any() and tr.eval_mask[150:].all() and tr.meta["start_frame"] == 150
    assert "reference_not_independent" in tr.tags and tr.meta["reference"]["independent"] is False
    assert "second device" in tr.meta["reference"]["note"] and tr.meta["device"] == "asus4"


def test_ronin_calibrated_as_the_authors_loader(tmp_path):
    """gyro_uncalib − imu_init_gyro_bias, imu_acce_scale·(acce − imu_acce_bias), game_rv rotated
    into the Tango frame through tango_ori[0] and start_calibration."""
    m = layouts.motion(200.0, 10.0, seed=7)
    layouts.write_ronin(tmp_path / "ronin", "seen_subjects_test_set", "a001_3", m)
    ds = get_dataset("ronin", tmp_path)
    tr = ds.load_trial("a001_3")
    assert np.allclose(tr.gyr, m.gyr, atol=1e-12) and np.allclose(tr.acc, m.acc, atol=1e-12)
    assert np.nanmax(angle_deg(tr.quat_ref, m.q)) < 1e-5                       # the Tango frame = the truth's
    ref = tr.meta["reference"]
    assert ref["source"].startswith("synced/game_rv") and ref["frame_rotation_tilt_deg"] < 1e-6
    assert ref["ori_errors"] == {"grv_ori_error": 4.5, "ekf_ori_error": 2.1, "gyro_integration_error": 12.3}
    assert tr.meta["calibration"]["imu_acce_scale"] == layouts.RONIN_CALIBRATION["imu_acce_scale"]
    assert ref["consistency"]["rate_rms_rad_s"] < 0.02 and ref["consistency"]["gravity_deg_median"] < 0.01
    ekf = ds.with_options(reference="ekf_ori").load_trial("a001_3")
    assert ekf.meta["reference"]["source"].startswith("pose/ekf_ori")
    err = angle_deg(ekf.quat_ref, m.q)          # the fixture's ekf_ori is 1° off in the body frame; the
    assert err[0] < 1e-6 and 0.5 < err.max() < 2.0  # authors' rotation pins its first sample onto the Tango pose
    with pytest.raises(ValueError, match=r"option reference = 'tango'"):
        ds.with_options(reference="tango")


def test_ronin_sequence_without_ekf_ori_loads_and_missing_calibration_is_named(tmp_path):
    m = layouts.motion(200.0, 6.0, seed=9)
    layouts.write_ronin(tmp_path / "ronin", "train_dataset_2", "a012_1", m, ekf=False)
    ds = get_dataset("ronin", tmp_path)
    tr = ds.load_trial("a012_1")
    assert np.nanmax(angle_deg(tr.quat_ref,
                               m.q)) < 1e-5 and tr.meta["reference"]["ori_errors"]["ekf_ori_error"] == 400.0
    with pytest.raises(ValueError, match=r"a012_1/data\.hdf5: field 'pose/ekf_ori': key missing"):
        ds.with_options(reference="ekf_ori").load_trial("a012_1")
    info = tmp_path / "ronin" / "train_dataset_2" / "a012_1" / "info.json"
    data = json.loads(info.read_text())
    del data["imu_acce_scale"]
    info.write_text(json.dumps(data))
    with pytest.raises(ValueError,
                       match=r"info\.json: field 'imu_acce_scale': missing \(the authors' loader calibrates"):
        ds.load_trial("a012_1")
    info.unlink()
    with pytest.raises(FileNotFoundError, match=r"info\.json \(it holds the calibration\): file not found"):
        ds.load_trial("a012_1")


# -- EuRoC and TUM-VI -----------------------------------------------------------------------------------------------
def test_euroc_fixture_resamples_ground_truth_onto_imu_time(tmp_path):
    m = layouts.motion(400.0, 12.0, seed=8)
    imu, gt = m.take(slice(0, None, 2)), m.take(slice(401, None, 2))   # GT: offset 2.5 ms, starts 1 s late
    seq = tmp_path / "euroc" / "V1_02_medium"
    layouts.write_imu0(seq, imu)
    layouts.write_euroc_gt(seq, gt)
    (tmp_path / "euroc" / "MH_01_easy").mkdir()                         # not a Vicon-room sequence
    ds = get_dataset("euroc", tmp_path)
    assert ds.trial_names() == ["V1_02_medium"]
    tr = ds.load_trial("V1_02_medium")
    assert np.allclose(tr.t, imu.t - imu.t[0], atol=1e-9) and tr.fs == pytest.approx(200.0)
    assert np.array_equal(tr.gyr, imu.gyr) and tr.mag is None
    valid = np.isfinite(tr.quat_ref[:, 0])
    assert not valid[tr.t < 1.0].any() and valid[tr.t > 1.01].all()
    assert np.nanmax(angle_deg(tr.quat_ref, imu.q)) < 0.02             # slerp over 2.5 ms
    assert tr.tags == ("room1", "medium") and tr.meta["reference"]["rate_hz"] == pytest.approx(200.0)


def test_euroc_fixture_ground_truth_biases_recorded_and_optionally_subtracted(tmp_path):
    m = layouts.motion(200.0, 12.0, seed=8)
    b_w = np.array([-0.002, 0.021, 0.077]) + 0.004 * np.sin(0.3 * m.t)[:, None]     # rad/s, drifting (ADIS-like)
    b_a = np.array([-0.013, 0.103, 0.093])                                          # m/s²
    seq = tmp_path / "euroc" / "V2_01_easy"
    layouts.write_imu0(seq, layouts.Motion(m.t, m.q, m.gyr + b_w, m.acc + b_a, m.mag))
    gt = slice(200, None)                                                           # GT starts 1 s late
    layouts.write_euroc_gt(seq, m.take(gt), b_w=b_w[gt], b_a=b_a)
    ds = get_dataset("euroc", tmp_path)
    raw = ds.load_trial("V2_01_easy")
    assert np.allclose(raw.gyr, m.gyr + b_w) and raw.meta["bias_subtracted"] is False
    bias = raw.meta["reference"]["imu_bias"]
    assert np.allclose(bias["b_w_RS_S_mean_rad_s"], b_w[gt].mean(axis=0), atol=1e-6)
    assert np.allclose(bias["b_a_RS_S_min_m_s2"], b_a) and np.allclose(bias["b_a_RS_S_max_m_s2"], b_a)
    # the diagnostic sees through the bias: raw, it looks like a misalignment
    c_raw, c = raw.meta["reference"]["consistency_raw"], raw.meta["reference"]["consistency"]
    assert c_raw["misalignment_deg"] > 0.1 > 0.001 > c["misalignment_deg"]
    assert c_raw["rate_rms_rad_s"] > 0.07 > 0.02 > c["rate_rms_rad_s"]
    assert c["gravity_deg_median"] < 0.01 < 0.3 < c_raw["gravity_deg_median"]
    sub = ds.with_options(subtract_bias=True).load_trial("V2_01_easy")
    assert sub.meta["bias_subtracted"] is True
    assert np.allclose(sub.gyr[200:], m.gyr[200:], atol=1e-9) and np.allclose(sub.acc, m.acc, atol=1e-9)
    assert np.allclose(sub.gyr[:200], m.gyr[:200] + b_w[:200] - b_w[200], atol=1e-9)   # held before the GT starts
    assert np.array_equal(sub.quat_ref, raw.quat_ref, equal_nan=True)


def test_tumvi_fixture_mocap_gap_becomes_nan(tmp_path):
    m = layouts.motion(600.0, 12.0, seed=9)
    imu, mocap = m.take(slice(0, None, 3)), m.take(slice(0, None, 5))  # 200 Hz IMU, 120 Hz mocap
    keep = ~((mocap.t > 6.0) & (mocap.t < 6.5))                        # occlusion: 0.5 s of mocap missing
    for variant in ("dataset-room3_512_16", "dataset-room3_1024_16"):
        seq = tmp_path / "tumvi" / variant
        layouts.write_imu0(seq, imu)
        layouts.write_tumvi_mocap(seq, mocap.take(keep))
    ds = get_dataset("tumvi", tmp_path)
    assert ds.trial_names() == ["room3"] and ds.load_trial("room3").meta["folder"] == "dataset-room3_512_16"
    tr = ds.load_trial("room3")
    valid = np.isfinite(tr.quat_ref[:, 0])
    assert not valid[(tr.t > 6.01) & (tr.t < 6.49)].any() and valid[tr.t < 5.9].all()
    assert valid[(tr.t > 6.6) & (tr.t <= mocap.t[-1])].all() and not valid[tr.t > mocap.t[-1]].any()
    assert np.nanmax(angle_deg(tr.quat_ref, imu.q)) < 0.05
    assert 0.95 < tr.meta["reference"]["coverage"] < 0.97 and tr.ref_frame == "z-up, arbitrary heading"
    # the authors' calibration: T_imu_marker = identity, no mocap time offset: read as is
    assert "T_imu_marker = identity" in tr.meta["reference"]["source"] and "body_alignment" not in tr.meta["reference"]
    assert "imu_bias" not in tr.meta["reference"] and "bias_subtracted" not in tr.meta


def test_every_catalogued_dataset_has_train_and_test_splits():
    from imubench.datasets.config import load_config
    cfg = load_config()["datasets"]
    for name, e in cfg.items():
        if name == "synthetic":
            continue
        assert {"train", "test"} <= set(e["splits"]), name
        for key in ("citation", "licence", "homepage", "layout", "adapter"):
            assert e.get(key), (name, key)
        assert e.get("downloads") or e.get("manual"), name


# -- the catalogue adapter: numbering and fingerprint ---------------------------------------------------------------
def test_trial_numbers_follow_the_papers_loader_order_not_the_names(tmp_path):
    """RoNIN numbers by ``set/sequence`` path, RIDI by folder name, OxIOD by relative path;
    unknown trials and datasets without a loader order (EuRoC) get None."""
    m = layouts.motion(200.0, 3.0, seed=7)
    layouts.write_ronin(tmp_path / "ronin", "unseen_subjects_test_set", "a000_1", m)
    layouts.write_ronin(tmp_path / "ronin", "train_dataset_1", "a043_2", m)
    ronin = get_dataset("ronin", tmp_path)
    assert [ronin.trial_number(n) for n in ("a043_2", "a000_1", "a999_9")] == [1, 2, None]
    assert ronin.trial_names() == ["a043_2", "a000_1"]
    layouts.write_ridi(tmp_path / "ridi", "hang_leg2", m)
    layouts.write_ridi(tmp_path / "ridi", "dan_body1", m)
    ridi = get_dataset("ridi", tmp_path)
    assert [ridi.trial_number(n) for n in ("dan_body1", "hang_leg2", "x")] == [1, 2, None]
    b = layouts.rotation((0, 0, 1), 0.0)
    layouts.write_oxiod(tmp_path / "oxiod", "slow walking", "data2", 3, m, b)
    layouts.write_oxiod(tmp_path / "oxiod", "handheld", "data1", 1, m, b)
    oxiod = get_dataset("oxiod", tmp_path)
    assert [oxiod.trial_number(n) for n in ("handheld_data1_imu1", "slow_walking_data2_imu3")] == [1, 2]
    layouts.write_imu0(tmp_path / "euroc" / "V1_02_medium", m)
    assert get_dataset("euroc", tmp_path).trial_number("V1_02_medium") is None


def test_catalog_fingerprint_leaves_the_shared_readers_and_cleanups_to_the_code_version(tmp_path, monkeypatch):
    """Editing the readers, clean-ups or alignment leaves a catalogue trial's (data) fingerprint
    as it was: code belongs to the code version (runner.provenance), not to the data's hash."""
    import inspect

    from imubench.datasets import align, cleanup, readers
    layouts.write_ridi(tmp_path / "ridi", "hang_leg2", layouts.motion(200.0, 3.0, seed=6))
    ds = get_dataset("ridi", tmp_path)
    before = ds.fingerprint("hang_leg2")
    assert ds.fingerprint("hang_leg2") == before
    getsource = inspect.getsource
    for module in (readers, cleanup, align):
        monkeypatch.setattr(inspect, "getsource", lambda obj, m=module: getsource(obj) + ("#" if obj is m else ""))
        assert ds.fingerprint("hang_leg2") == before, module.__name__
        monkeypatch.setattr(inspect, "getsource", getsource)
