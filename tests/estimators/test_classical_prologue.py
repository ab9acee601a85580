"""The compiled filters' per-call prologue (initial attitude) in compiled scalar code: the tilt
bit for bit as the numpy function, the TRIAD to rounding (2 ulp), estimates unchanged to 1e-12."""
import numpy as np
import pytest

from imubench.core import quat as Q
from imubench.estimators import get_estimator
from imubench.estimators.classical._common import quat_from_acc_mag, tilt_q0
from imubench.estimators.floors import tilt_from_acc


def _bits(x):
    return np.asarray(x, dtype=np.float64).view(np.int64)


def test_tilt_q0_is_bit_identical_to_tilt_from_acc():
    rng = np.random.default_rng(0)
    acc = rng.normal(size=(5000, 3)) * rng.uniform(0.05, 40.0, (5000, 1))
    acc[:500, :2] *= 1e-9                        # nearly along ±z (the antiparallel branch for −z)
    special = np.array([[0.0, 0.0, 9.81], [0.0, 0.0, -9.81], [0.0, 0.0, -1e-3], [1e-7, 0.0, -9.81],
                        [0.0, 1e-7, -9.81], [9.81, 0.0, 0.0], [0.0, -9.81, 0.0], [-0.0, 0.0, 9.81],
                        [1e-300, 0.0, -1.0]])
    for a in np.vstack([acc, special]):
        got = np.array(tilt_q0(*map(float, a)))
        want = tilt_from_acc(a)
        assert np.array_equal(_bits(got), _bits(want)), (a, got, want)
    with np.errstate(invalid="ignore", divide="ignore"):
        assert np.isnan(tilt_q0(0.0, 0.0, 0.0)).all() and np.isnan(tilt_from_acc(np.zeros(3))).all()


def numpy_triad(acc, mag):
    """The TRIAD initialisation as it was written with numpy (the previous code path)."""
    up = acc / np.linalg.norm(acc)
    east = np.cross(mag, up)
    east = east / np.linalg.norm(east)
    return Q.from_matrix(np.stack([east, np.cross(up, east), up]))


def test_triad_q0_matches_the_numpy_triad_to_rounding():
    """Not bit for bit: numpy's 1-D norm is a BLAS dot (fused multiply-adds on this machine), the
    compiled one sums in order; both are correctly rounded to within 2 ulp."""
    rng = np.random.default_rng(1)
    acc = rng.normal(size=(3000, 3)) * rng.uniform(0.05, 40.0, (3000, 1))
    mag = rng.normal(size=(3000, 3)) * rng.uniform(1.0, 80.0, (3000, 1))
    for a, m in zip(acc, mag, strict=True):
        got = quat_from_acc_mag(a, m)
        assert got[0] >= 0 and abs(np.linalg.norm(got) - 1) < 4e-16
        assert np.max(np.abs(got - numpy_triad(a, m))) < 1e-15, (a, m)
    # magnetometer along gravity: heading unobservable, the tilt
    assert np.array_equal(quat_from_acc_mag(np.array([0.0, 0.0, 9.81]), np.array([0.0, 0.0, -40.0])),
                          tilt_from_acc(np.array([0.0, 0.0, 1.0])))


@pytest.mark.parametrize("name", ["madgwick9d", "mahony9d", "ekf9d", "cf9d"])
def test_9d_estimates_equal_those_from_the_numpy_initialisation(synthetic_trials, name):
    est = get_estimator(name)
    for tr in synthetic_trials[:4]:
        old = get_estimator(name, q0=tuple(numpy_triad(tr.acc[0], tr.mag[0]))).estimate(tr)
        assert np.max(np.abs(est.estimate(tr) - old)) < 1e-12


def test_sample_periods_are_remembered_per_trial_and_forgotten_with_it(synthetic_trials):
    import gc

    from imubench.estimators.classical import _common

    tr = synthetic_trials[2].replace(name="periods")
    first = _common.sample_periods(tr.sensors())
    assert _common.sample_periods(tr.sensors()) is first and not first.flags.writeable
    assert np.array_equal(first, np.full(tr.n, 1.0 / tr.fs))
    # another rate for the same timestamps is computed anew
    from imubench.core.trial import Sensors
    doubled = Sensors(t=tr.t, fs=tr.fs * 2, gyr=tr.gyr, acc=tr.acc, mag=None, uniform=False)
    assert np.array_equal(_common.sample_periods(doubled), doubled.dt)
    # writable time arrays are never remembered
    t = np.arange(10) / 100.0
    s = Sensors(t=t, fs=100.0, gyr=np.zeros((10, 3)), acc=np.zeros((10, 3)), mag=None, uniform=True)
    assert _common.sample_periods(s) is not _common.sample_periods(s)
    key = id(tr.t)
    del tr, first, doubled
    gc.collect()
    assert key not in _common._PERIODS


def test_q0_is_checked_once_by_its_param_spec_and_normalised(synthetic_trials):
    """A bad ``q0`` is refused by the estimator's ``param_spec`` before any estimate (the one
    check); a given one is normalised: ``(2, 0, 0, 0)`` starts where ``(1, 0, 0, 0)`` does."""
    import pytest

    from imubench.estimators.classical import _common
    tr = synthetic_trials[0]
    for bad in ([0, 0, 0, 0], [1, 0, 0], [float("nan"), 0, 0, 1], "north"):
        with pytest.raises(ValueError, match=r"madgwick': q0: expected 4 numbers w,x,y,z or 'broad' or None"):
            get_estimator("madgwick", q0=bad).estimate(tr)
    assert not hasattr(_common, "check_q0")
    a = get_estimator("madgwick", q0=(2.0, 0.0, 0.0, 0.0)).estimate(tr)
    b = get_estimator("madgwick", q0=(1.0, 0.0, 0.0, 0.0)).estimate(tr)
    np.testing.assert_array_equal(a, b)
