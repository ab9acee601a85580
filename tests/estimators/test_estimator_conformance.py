"""Every registered estimator against every applicable conformance check (one case each)."""
from __future__ import annotations

import numpy as np
import pytest

from imubench.core import quat as Q
from imubench.core.metrics import error_angles
from imubench.estimators import checks
from imubench.estimators.base import Estimator, EstimatorTags
from imubench.estimators.floors import tilt_from_acc


@checks.parametrize_with_checks()
def test_estimator_conformance(name, check):
    checks.pytest_run_check(name, check)


class _Base(Estimator):
    """A reasonable 9D-free estimator to break one property at a time: accelerometer tilt."""

    name = "broken"
    tags = EstimatorTags()
    param_help = {}
    tuning = "none"

    def __init__(self):
        pass

    def _estimate(self, s):
        return tilt_from_acc(s.acc)


class _NotUnit(_Base):
    def _estimate(self, s):
        return 1.01 * tilt_from_acc(s.acc)


class _Undocumented(_Base):
    def __init__(self, gain: float = 1.0):
        self.gain = gain


class _Random(_Base):
    def _estimate(self, s):
        return Q.normalize(tilt_from_acc(s.acc) + np.random.default_rng().normal(scale=1e-3, size=(s.n, 4)))


class _Mutating(_Base):
    def _estimate(self, s):
        s.gyr[0, 0] = 0.0
        return tilt_from_acc(s.acc)


class _NaNOnZeroAcc(_Base):
    def _estimate(self, s):
        with np.errstate(invalid="ignore", divide="ignore"):
            a = s.acc / np.linalg.norm(s.acc, axis=1, keepdims=True)
        return Q.normalize(np.concatenate([1.0 + a[:, 2:3], a[:, 1:2], -a[:, 0:1], np.zeros((s.n, 1))], axis=1))


class _GridMismatch(_Base):
    def _estimate_grid(self, sensors, params):
        return [np.stack([Q.identity(x.n)] * len(params)) for x in sensors]


class _WithGain(_Base):
    """Accelerometer tilt turned by a heading of ``gain`` rad: a parameter that changes the output."""

    param_help = {"gain": "heading added to the tilt, rad"}

    def __init__(self, gain: float = 1.0):
        self.gain = gain

    def _estimate(self, s):
        return Q.mul(Q.from_heading(np.full(s.n, self.gain)), tilt_from_acc(s.acc))


class _IgnoresSettings(_WithGain):
    """A grid kernel that runs every setting with the estimator's own parameters."""

    def _estimate_grid(self, sensors, params):
        return [np.stack([self._estimate(x)] * len(params)) for x in sensors]


class _CausalWithLookahead(_Base):
    tags = EstimatorTags(causal=True, lookahead_samples=5)


class _Frozen(_Base):
    def _estimate(self, s):
        return Q.identity(s.n)


class _HoldsOnZeroGyro(_Base):
    """ahrs' defect: no update at all when the gyroscope sample is exactly zero."""

    def _estimate(self, s):
        q = tilt_from_acc(s.acc)
        for k in range(1, s.n):
            if not np.any(s.gyr[k]):
                q[k] = q[k - 1]
        return q


class _HeadingLess9D(_Base):
    tags = EstimatorTags(uses_mag=True, estimates_heading=True)


class _AcceptsMissingMag(_HeadingLess9D):
    def estimate(self, trial):  # skips the base class's magnetometer check
        return self._estimate(trial.sensors())


class _Peeks(_Base):
    def _estimate(self, s):
        return Q.mul(Q.from_heading(np.full(s.n, s.gyr[-1, 0])), tilt_from_acc(s.acc))


#: check -> the broken estimators it must reject
BROKEN = {
    "check_output_contract": [_NotUnit], "check_params": [_Undocumented, _CausalWithLookahead],
    "check_deterministic": [_Random], "check_input_not_mutated": [_Mutating],
    "check_degenerate_samples": [_NaNOnZeroAcc], "check_estimate_grid": [_GridMismatch, _IgnoresSettings],
    "check_static_tilt": [_Frozen], "check_zero_gyro": [_HoldsOnZeroGyro], "check_rotation_tracked": [_Base],
    "check_heading_north": [_HeadingLess9D], "check_mag_required": [_AcceptsMissingMag], "check_causal": [_Peeks],
}


def test_every_check_has_a_broken_estimator():
    assert set(BROKEN) == {c.name for c in checks.CHECKS}


@pytest.mark.parametrize("check, broken", [pytest.param(c, b, id=f"{c}-{b.__name__}")
                                           for c in sorted(BROKEN) for b in BROKEN[c]])
def test_each_check_rejects_its_broken_estimator(check, broken):
    func = next(c.func for c in checks.CHECKS if c.name == check)
    with pytest.raises(AssertionError):
        func(broken())


def test_the_new_broken_estimators_fail_for_their_defect():
    """Unbroken, they pass; broken, the check names the defect."""
    checks.check_params(_Base())
    checks.check_estimate_grid(_WithGain())
    with pytest.raises(AssertionError, match="tagged causal with lookahead_samples = 5"):
        checks.check_params(_CausalWithLookahead())
    with pytest.raises(AssertionError, match="per-setting parameters ignored"):
        checks.check_estimate_grid(_IgnoresSettings())
    assert checks._grid_settings(_WithGain(), checks.motion_trial()) == [{"gain": 0.8}, {}]
    assert checks._grid_settings(_Base(), checks.motion_trial()) == [{}, {}]


def test_zero_gyro_defect_is_caught_only_by_the_zero_gyro_check():
    checks.check_static_tilt(_HoldsOnZeroGyro())  # nonzero gyro: fine
    with pytest.raises(AssertionError, match="exact-zero"):
        checks.check_zero_gyro(_HoldsOnZeroGyro())


def test_check_trials_are_consistent():
    """The check trials' sensors agree with their references (noise-free ones exactly)."""
    tr = checks.rotation_trial()
    acc_pred = Q.rotate(Q.conj(tr.quat_ref), [0.0, 0.0, checks.GRAVITY])
    np.testing.assert_allclose(tr.acc, acc_pred, atol=1e-9)
    mag_pred = Q.rotate(Q.conj(tr.quat_ref), checks.FIELD_ENU)
    np.testing.assert_allclose(tr.mag, mag_pred, atol=1e-9)
    st = checks.static_tilt_trial(100.0, zero_gyro=True)
    assert np.all(st.gyr == 0.0)
    first_tilt_error = np.degrees(error_angles(tilt_from_acc(st.acc[:1]), st.quat_ref[:1])["inclination"][0])
    assert first_tilt_error > 10.0  # estimators start wrong
    incl = np.degrees(np.arccos(np.clip(Q.rotate(st.quat_ref[-1], [0.0, 0.0, 1.0])[2], -1, 1)))
    assert incl == pytest.approx(35.0, abs=1e-6)
    # a 6D trial really has no magnetometer, the degenerate one has exact zeros
    assert checks.motion_trial(mag=False).mag is None
    d = checks.degenerate_trial()
    assert all(np.any(np.all(x == 0, axis=1)) for x in (d.acc, d.mag, d.gyr))


def test_expected_failures_name_real_checks():
    from imubench.estimators.base import _REGISTRY
    for name in checks.list_estimators():
        obj = _REGISTRY[name]
        if isinstance(obj, type):
            checks.expected_failures(name, obj)  # raises on unknown check names
    with pytest.raises(ValueError, match="unknown checks"):
        checks.expected_failures("x", type("X", (), {"expected_failed_checks": {"check_nothing": "?"}}))


def test_check_estimator_reports_all_checks():
    res = checks.check_estimator("acc")
    assert [r.check for r in res] == [c.name for c in checks.CHECKS]
    status = {r.check: r.status for r in res}
    assert status["check_rotation_tracked"] == "xfailed"
    assert status["check_heading_north"] == "skipped"
    assert status["check_static_tilt"] == "passed"


def test_unknown_parameter_names_are_all_reported_by_every_entry_point():
    """One check (``Estimator.check_param_names``) behind get_estimator, set_params, estimate_grid,
    the planner and parameter files: every unknown name is listed, with the valid ones."""
    from imubench.estimators import get_estimator
    from imubench.runner.plan import EstimatorSpec
    from imubench.tuning.params import validate_params
    calls = [lambda: get_estimator("madgwick", gamma=1, zeta=2),
             lambda: get_estimator("madgwick").set_params(gamma=1, zeta=2),
             lambda: get_estimator("madgwick").estimate_grid([], [{"gamma": 1, "zeta": 2}]),
             lambda: EstimatorSpec.make("madgwick", {"gamma": 1, "zeta": 2}),
             lambda: validate_params({"madgwick": {"gamma": 1, "zeta": 2}}, source="p.json")]
    for call in calls:
        with pytest.raises(ValueError,
                           match=r"estimator 'madgwick' has no parameters 'gamma', 'zeta'; parameters: beta"):
            call()
    with pytest.raises(ValueError, match=r"^p\.json: "):
        validate_params({"madgwick": {"gamma": 1}}, source="p.json")
