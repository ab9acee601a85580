"""Each adapter on fixture files written in its dataset's published layout from synthetic motion:
the recovered trial must match the synthetic truth (time, units, frames, quaternion order)."""

import numpy as np
import published_layouts as L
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
    return L.motion(100.0, 25.0, seed=3)


# -- alignment maths ------------------------------------------------------------------------------------
def test_kabsch_recovers_a_known_rotation():
    rng = np.random.default_rng(0)
    R = Q.to_matrix(L.rotation((1, 2, 3), 37.0))
    a = rng.normal(size=(50, 3))
    assert np.allclose(kabsch(a, a @ R.T), R, atol=1e-12)


def test_body_alignment_from_rates_and_refusal_for_one_axis_motion(m100):
    b = L.rotation((0.3, -1, 0.2), 12.0)
    seen = L.in_body(m100, b)             # sensor rotated by b relative to the reference body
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
    m = L.motion(285.714, 12.0, seed=5)
    L.write_broad(tmp_path / "broad", "07_undisturbed_fast_rotation_B", m, 285.714, fmt)
    tr = get_dataset("broad", tmp_path).load_trial("07_undisturbed_fast_rotation_B")
    assert tr.fs == pytest.approx(285.714) and tr.ref_frame == "ENU" and tr.heading_valid
    assert np.allclose(tr.gyr, m.gyr) and np.allclose(tr.acc, m.acc) and np.allclose(tr.mag, m.mag)
    assert np.isnan(tr.quat_ref[100:130]).all() and np.allclose(np.delete(tr.quat_ref, range(100, 130), 0),
                                                                np.delete(m.q, range(100, 130), 0))
    assert np.array_equal(tr.eval_mask, m.t >= 5.0) and tr.tags == ("undisturbed", "rotation", "slow")
    assert tr.meta["paper_number"] == 7


# -- RepoIMU --------------------------------------------------------------------------------------------------
def test_repoimu_tstick_fixture_recovers_truth_up_to_heading(tmp_path, m100):
    b = L.rotation((1, 0.1, -0.2), 2.7)                   # IMU -> marker, like the real rig
    L.write_repoimu_tstick(tmp_path / "repoimu", "TStick_Test08_Trial1", m100, b)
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
    L.write_repoimu_tstick(tmp_path / "repoimu", "TStick_Test01_Static", m100, Q.identity(), static=True)
    m = L.motion(150.0, 12.0, seed=4)
    rng = np.random.default_rng(4)                          # sensor noise: every IMU refresh is new data
    m.gyr, m.acc = m.gyr + rng.normal(0, 1e-3, m.gyr.shape), m.acc + rng.normal(0, 1e-2, m.acc.shape)
    path, unique = L.write_repoimu_pendulum(tmp_path / "repoimu", "Pendulum_Test03_Trial1_Segment_1", m, hold=3)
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
    _, units = L.write_sassari(tmp_path / "sassari", "medium_v4", m100)
    ds = get_dataset("sassari", tmp_path)
    assert ds.trial_names() == [f"medium_v4_{u}" for u in L.SASSARI_UNITS]
    for u, truth in units.items():
        tr = ds.load_trial(f"medium_v4_{u}")
        assert tr.fs == 100.0 and np.allclose(tr.t, m100.t)
        assert np.allclose(tr.gyr, truth.gyr) and np.allclose(tr.mag, truth.mag)
        assert np.nanmax(angle_deg(tr.quat_ref, truth.q)) < 0.05, u
        assert np.isnan(tr.quat_ref[50:60]).all() and not tr.eval_mask[50:60].any()
        assert tr.meta["vendor"] and "a.u." in tr.meta["mag_units"]
    assert ds.trial_number("medium_v4_SH1") == 3                  # only one file: medium is first


# -- OxIOD ------------------------------------------------------------------------------------------------------
def test_oxiod_fixture_units_quaternion_order_and_alignment(tmp_path, m100):
    b = L.rotation((0.05, 0.02, 1.0), 178.0)                      # Vicon object ~180° from the phone
    L.write_oxiod(tmp_path / "oxiod", "slow walking", "data2", 3, m100, b)
    L.write_oxiod(tmp_path / "oxiod", "large scale", "floor1", 1, m100, b)          # not indexed
    ds = get_dataset("oxiod", tmp_path)
    assert ds.trial_names() == ["slow_walking_data2_imu3"]
    tr = ds.load_trial("slow_walking_data2_imu3")
    assert tr.fs == 100.0 and np.allclose(tr.t, np.arange(m100.n) / 100.0)
    assert np.allclose(tr.acc, m100.acc, atol=1e-6)                # −(gravity + user_acc)·g
    assert np.allclose(tr.gyr, m100.gyr) and np.allclose(tr.mag, m100.mag)
    assert np.nanmax(angle_deg(tr.quat_ref, m100.q)) < 0.05
    assert abs(tr.meta["reference"]["body_alignment"]["angle_deg"] - 178.0) < 0.05
    assert "1 distinct values" in tr.meta["time"]


# -- RIDI --------------------------------------------------------------------------------------------------------
def test_ridi_fixture_time_in_ns_and_tango_reference(tmp_path):
    m = L.motion(200.0, 15.0, seed=6)
    L.write_ridi(tmp_path / "ridi", "hang_leg2", m)
    L.write_ridi(tmp_path / "ridi", "dan_body1", m, magnet=False)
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
    m = L.motion(200.0, 10.0, seed=7)
    L.write_ronin(tmp_path / "ronin", "unseen_subjects_test_set", "a043_2", m, start_frame=150)
    L.write_ronin(tmp_path / "ronin", "train_dataset_1", "a000_1", m)
    ds = get_dataset("ronin", tmp_path)
    assert ds.trial_names() == ["a000_1", "a043_2"]
    tr = ds.load_trial("a043_2")
    assert np.allclose(tr.t, m.t) and np.allclose(tr.gyr, m.gyr) and np.allclose(tr.acc, m.acc)
    assert np.nanmax(angle_deg(tr.quat_ref, m.q)) < 1e-5
    assert not tr.eval_mask[:150].any() and tr.eval_mask[150:].all()
    assert "reference_not_independent" in tr.tags and tr.meta["reference"]["independent"] is False
    assert "second device" in tr.meta["reference"]["note"] and tr.meta["device"] == "asus4"


# -- EuRoC and TUM-VI -----------------------------------------------------------------------------------------------
def test_euroc_fixture_resamples_ground_truth_onto_imu_time(tmp_path):
    m = L.motion(400.0, 12.0, seed=8)
    imu, gt = m.take(slice(0, None, 2)), m.take(slice(401, None, 2))   # GT: offset 2.5 ms, starts 1 s late
    seq = tmp_path / "euroc" / "V1_02_medium"
    L.write_imu0(seq, imu)
    L.write_euroc_gt(seq, gt)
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


def test_tumvi_fixture_mocap_gap_becomes_nan(tmp_path):
    m = L.motion(600.0, 12.0, seed=9)
    imu, mocap = m.take(slice(0, None, 3)), m.take(slice(0, None, 5))  # 200 Hz IMU, 120 Hz mocap
    keep = ~((mocap.t > 6.0) & (mocap.t < 6.5))                        # occlusion: 0.5 s of mocap missing
    for variant in ("dataset-room3_512_16", "dataset-room3_1024_16"):
        seq = tmp_path / "tumvi" / variant
        L.write_imu0(seq, imu)
        L.write_tumvi_mocap(seq, mocap.take(keep))
    ds = get_dataset("tumvi", tmp_path)
    assert ds.trial_names() == ["room3"] and ds.load_trial("room3").meta["folder"] == "dataset-room3_512_16"
    tr = ds.load_trial("room3")
    valid = np.isfinite(tr.quat_ref[:, 0])
    assert not valid[(tr.t > 6.01) & (tr.t < 6.49)].any() and valid[tr.t < 5.9].all()
    assert valid[(tr.t > 6.6) & (tr.t <= mocap.t[-1])].all() and not valid[tr.t > mocap.t[-1]].any()
    assert np.nanmax(angle_deg(tr.quat_ref, imu.q)) < 0.05
    assert 0.95 < tr.meta["reference"]["coverage"] < 0.97 and tr.ref_frame == "z-up, arbitrary heading"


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
