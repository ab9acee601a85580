"""Trial validation: every bad-input case gives a TrialValidationError naming dataset, trial, field."""
import numpy as np
import pytest

from imubench.core import quat as Q
from imubench.core.trial import Trial, TrialValidationError


def good(**changes):
    n = 200
    rng = np.random.default_rng(0)
    q = Q.normalize(rng.normal(size=(n, 4)))
    fields = dict(dataset="ds", name="tr", t=np.arange(n) / 100.0, fs=100.0, gyr=rng.normal(0, 0.5, (n, 3)),
                  acc=Q.rotate(Q.conj(q), np.array([0, 0, 9.81])), mag=np.full((n, 3), 25.0), quat_ref=q)
    fields.update(changes)
    return fields


def test_good_trial_is_frozen_and_read_only():
    tr = Trial(**good())
    assert tr.uniform and tr.n == 200 and tr.eval_mask.all()
    with pytest.raises(ValueError):
        tr.gyr[0, 0] = 1.0
    with pytest.raises(AttributeError):
        tr.fs = 50.0


@pytest.mark.parametrize("field, value, match", [
    ("gyr", np.zeros((199, 3)), "expected shape"),
    ("acc", np.zeros((200, 2)), "expected shape"),
    ("quat_ref", np.zeros((200, 3)), "expected shape"),
    ("t", np.r_[0, np.arange(1, 200) / 100.0][::-1], "not strictly increasing"),
    ("t", np.r_[0.0, 0.0, np.arange(2, 200) / 100.0], "duplicate timestamp"),
    ("fs", -1.0, "positive"),
    ("ref_frame", "NED", "ref_frame|must be one of"),
])
def test_shape_time_and_frame_errors(field, value, match):
    with pytest.raises(TrialValidationError, match=match) as info:
        Trial(**good(**{field: value}))
    assert info.value.dataset == "ds" and info.value.trial == "tr" and info.value.field == field
    assert "ds/tr" in str(info.value)


def test_non_finite_sensor_values():
    g = good()
    g["gyr"][17, 1] = np.nan
    with pytest.raises(TrialValidationError, match="non-finite samples .first at sample 17"):
        Trial(**g)


def test_gyro_in_degrees_is_caught():
    g = good()
    g["gyr"] = np.degrees(g["gyr"]) * 20
    with pytest.raises(TrialValidationError, match="deg/s"):
        Trial(**g)


def test_acc_in_g_is_caught():
    g = good()
    g["acc"] = g["acc"] / 9.81
    with pytest.raises(TrialValidationError, match="in g"):
        Trial(**g)


def test_mag_in_gauss_is_caught():
    g = good()
    g["mag"] = g["mag"] / 100.0
    with pytest.raises(TrialValidationError, match="gauss"):
        Trial(**g)


def test_non_unit_reference_and_partial_nan():
    g = good()
    g["quat_ref"][5] *= 1.1
    with pytest.raises(TrialValidationError, match="not unit quaternions"):
        Trial(**g)
    g = good()
    g["quat_ref"][5, 2] = np.nan
    with pytest.raises(TrialValidationError, match="partly NaN"):
        Trial(**g)


def test_nan_reference_rows_are_allowed():
    g = good()
    g["quat_ref"][10:20] = np.nan
    assert Trial(**g).n == 200


def test_bad_eval_mask():
    with pytest.raises(TrialValidationError, match="eval_mask"):
        Trial(**good(eval_mask=np.ones(10, bool)))


def test_sensors_view_hides_reference():
    s = Trial(**good()).sensors()
    assert not hasattr(s, "quat_ref") and s.dt[0] == pytest.approx(0.01)


def test_nonuniform_detected():
    t = np.cumsum(np.r_[0.0, np.full(199, 0.01)])
    t[100:] += 0.05
    assert not Trial(**good(t=t)).uniform


def test_unknown_split_message_is_plural_in_good_english():
    from imubench.core.names import UnknownNameError
    msg = str(UnknownNameError("split of dataset 'broad'", "tset", ["test", "train"],
                               plural="splits of dataset 'broad'"))
    assert "Valid splits of dataset 'broad': test, train" in msg and "'broad's" not in msg
    assert "Valid estimators: a" in str(UnknownNameError("estimator", "x", ["a"]))


def test_row_checks_match_numpys_own_bit_for_bit_and_flag_every_non_finite_value():
    """core.checks (the one-pass validation of loading) against the numpy expressions it replaces."""
    from imubench.core.checks import all_finite, row_norms, row_sq_norms

    rng = np.random.default_rng(3)
    for a in (rng.normal(size=(1001, 3)), rng.normal(size=(999, 4)) * 1e3, np.asfortranarray(rng.normal(size=(77, 4)))):
        assert np.array_equal(row_norms(a), np.linalg.norm(a, axis=1))
        assert np.array_equal(row_sq_norms(a), np.add.reduce(a * a, axis=1))
        assert all_finite(a)
        for bad in (np.nan, np.inf, -np.inf):
            b = a.copy()
            b[len(b) // 2, 1] = bad
            assert not all_finite(b) and np.isnan(row_sq_norms(b)[len(b) // 2]) == np.isnan(bad)
    assert not all_finite(np.array([1e308, 1e308]))      # overflow reads as "look closer", never as fine


def test_huge_or_partly_nan_reference_rows_are_still_rejected():
    base = dict(dataset="d", name="n", t=np.arange(10) / 10.0, fs=10.0, gyr=np.zeros((10, 3)),
                acc=np.tile([0.0, 0.0, 9.81], (10, 1)))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (10, 1))
    huge = q.copy()
    huge[4] = [1e200, 0.0, 0.0, 0.0]                       # finite, but its square overflows
    with pytest.raises(TrialValidationError, match="not unit quaternions.*sample 4"):
        Trial(quat_ref=huge, **base)
    part = q.copy()
    part[6, 2] = np.nan
    with pytest.raises(TrialValidationError, match="1 rows are partly NaN"):
        Trial(quat_ref=part, **base)
    missing = q.copy()
    missing[2:5] = np.nan
    assert np.isnan(Trial(quat_ref=missing, **base).quat_ref[2:5]).all()
