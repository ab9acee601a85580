"""Parity of imubench's compiled filters with reference implementations and closed forms."""
from __future__ import annotations

import numpy as np
import pytest

from imubench.core import quat as Q
from imubench.core.trial import Trial
from imubench.datasets.synthetic import SEED, SPECS, generate_trial
from imubench.estimators import get_estimator
from imubench.estimators.classical import conventions
from imubench.estimators.classical import ekf as ekf_mod
from imubench.estimators.classical._common import quat_from_acc_mag, sample_periods
from imubench.estimators.floors import tilt_from_acc

PARITY_TOL = 1e-9


def synthetic(name: str, n: int | None = None) -> Trial:
    """A built-in synthetic trial (noisy: no exact-zero gyroscope samples), optionally its first n samples."""
    i = next(i for i, s in enumerate(SPECS) if s.name == name)
    t = generate_trial(SPECS[i], SEED + i)
    if n is None:
        return t
    cut = {k: getattr(t, k)[:n] for k in ("t", "gyr", "acc", "mag", "quat_ref", "eval_mask")}
    return t.replace(**cut)


def start_attitude(s, use_mag: bool) -> np.ndarray:
    """An initial attitude from the mean of the first 20 samples: close to the truth but not
    built from sample 0 alone (where Madgwick's normalised gradient is rounding noise)."""
    acc = s.acc[:20].mean(axis=0)
    return quat_from_acc_mag(acc, s.mag[:20].mean(axis=0)) if use_mag else tilt_from_acc(acc)


def same_rotation(a: np.ndarray, b: np.ndarray) -> float:
    """Largest component difference of two quaternion arrays after aligning signs."""
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return float(np.max(np.abs(a - sign * b)))


@pytest.fixture(scope="module")
def trial():
    return synthetic("combined_100hz", 3000)


def test_trial_has_no_exact_zero_gyro(trial):
    assert not np.any(np.all(trial.gyr == 0.0, axis=1))


@pytest.mark.parametrize("name,use_mag", [("madgwick", False), ("madgwick9d", True)])
@pytest.mark.parametrize("beta", [0.033, 0.3])
def test_madgwick_matches_ahrs(trial, name, use_mag, beta):
    s = trial.sensors()
    q0 = start_attitude(s, use_mag)
    q = get_estimator(name, beta=beta, q0=tuple(q0)).estimate(trial)
    ref = conventions.ahrs_madgwick(s.gyr, s.acc, s.mag if use_mag else None, sample_periods(s), q0, beta)
    assert same_rotation(q, ref) <= PARITY_TOL


@pytest.mark.parametrize("name,use_mag", [("mahony", False), ("mahony9d", True)])
@pytest.mark.parametrize("kp,ki", [(1.0, 0.3), (0.5, 0.002)])  # ahrs refuses k_I = 0
def test_mahony_matches_ahrs(trial, name, use_mag, kp, ki):
    s = trial.sensors()
    q0 = start_attitude(s, use_mag)
    q = get_estimator(name, kp=kp, ki=ki, q0=tuple(q0)).estimate(trial)
    ref = conventions.ahrs_mahony(s.gyr, s.acc, s.mag if use_mag else None, sample_periods(s), q0, kp, ki)
    assert same_rotation(q, ref) <= PARITY_TOL


def _static_zero_gyro(n=1500, fs=100.0, tilt_deg=30.0):
    """A static tilted sensor whose gyroscope reads exactly zero; reference known."""
    q_true = Q.from_axis_angle([1.0, 0.5, 0.0], np.radians(tilt_deg))
    acc = np.tile(Q.rotate(Q.conj(q_true), [0.0, 0.0, 9.81]), (n, 1))
    mag = np.tile(Q.rotate(Q.conj(q_true), [0.0, 20.0, -44.0]), (n, 1))
    return Trial(dataset="test", name="static_zero_gyro", t=np.arange(n) / fs, fs=fs, gyr=np.zeros((n, 3)),
                 acc=acc, mag=mag, quat_ref=np.tile(q_true, (n, 1)))


@pytest.mark.parametrize("name", ["madgwick", "mahony"])
def test_exact_zero_gyro_converges_where_ahrs_does_not(name):
    """ahrs skips the whole update on an exact-zero gyroscope sample: from a wrong start it
    never converges on a static trial. Ours does."""
    tr = _static_zero_gyro()
    s = tr.sensors()
    wrong = np.array([1.0, 0.0, 0.0, 0.0])  # level, 30° off
    params = {"beta": 0.1} if name == "madgwick" else {"kp": 1.0, "ki": 1e-3}
    ours = get_estimator(name, q0=tuple(wrong), **params).estimate(tr)
    ref_fn = conventions.ahrs_madgwick if name == "madgwick" else conventions.ahrs_mahony
    ref = ref_fn(s.gyr, s.acc, None, sample_periods(s), wrong, *params.values())
    from imubench.core.metrics import error_angles
    incl_ours = np.degrees(error_angles(ours[-1:], tr.quat_ref[-1:])["inclination"][0])
    incl_ahrs = np.degrees(error_angles(ref[-1:], tr.quat_ref[-1:])["inclination"][0])
    # Madgwick's normalised step keeps it chattering by about β Δt (quaternion units)
    assert incl_ours < (0.2 if name == "madgwick" else 0.05)
    assert incl_ahrs == pytest.approx(30.0, abs=1e-6)


@pytest.mark.parametrize("name", ["ekf", "ekf9d"])
def test_ekf_numba_twin_matches_filterpy(name):
    tr = synthetic("fast_rotation_200hz", 1500)
    twin = get_estimator(name).estimate(tr)
    fp = get_estimator(name, backend="filterpy").estimate(tr)
    assert np.all(np.isfinite(twin))
    assert same_rotation(twin, fp) <= PARITY_TOL


def test_ekf_twin_matches_filterpy_with_degenerate_samples():
    """Exact-zero accelerometer and magnetometer samples skip their updates in both paths."""
    tr = synthetic("slow_rotation_100hz", 800)
    acc, mag = tr.acc.copy(), tr.mag.copy()
    acc[100:103] = 0.0
    mag[200:204] = 0.0
    tr = tr.replace(acc=acc, mag=mag)
    params = dict(gyr_noise=0.02, bias_noise=1e-3, acc_noise=0.2, mag_noise=1.0, bias_sigma0=0.05)
    twin = get_estimator("ekf9d", **params).estimate(tr)
    fp = get_estimator("ekf9d", backend="filterpy", **params).estimate(tr)
    assert same_rotation(twin, fp) <= PARITY_TOL


@pytest.mark.parametrize("dy,dz", [(0.0, 1.0), (0.4, -0.9)])
def test_ekf_measurement_jacobian_is_the_derivative(dy, dz):
    rng = np.random.default_rng(3)
    q = rng.normal(size=4)  # not unit: the homogeneous forms hold off the sphere too
    H = ekf_mod._h_jac(q, dy, dz)
    eps = 1e-6
    num = np.stack([(ekf_mod._h_vec(q + eps * e, dy, dz) - ekf_mod._h_vec(q - eps * e, dy, dz))[:, 0] / (2 * eps)
                    for e in np.eye(4)], axis=1)
    np.testing.assert_allclose(H[:, :4], num, atol=1e-8)
    assert np.all(H[:, 4:] == 0)
    qn = q / np.linalg.norm(q)
    np.testing.assert_allclose(ekf_mod._h_vec(qn, dy, dz)[:, 0], Q.rotate(Q.conj(qn), [0.0, dy, dz]), atol=1e-12)


def test_ekf_process_model_is_q_times_delta():
    rng = np.random.default_rng(4)
    q = Q.normalize(rng.normal(size=4))
    omega, h = rng.normal(size=3), 0.01
    d = ekf_mod._delta(omega, h)
    np.testing.assert_allclose(d, Q.exp_rotvec(omega * h), atol=1e-15)
    np.testing.assert_allclose(ekf_mod._right(d) @ q, Q.mul(q, d), atol=1e-15)
    v = rng.normal(size=3)
    np.testing.assert_allclose(ekf_mod._xi(q) @ v, Q.mul(q, np.r_[0.0, v]), atol=1e-15)


def test_cf_with_infinite_time_constant_is_exact_gyro_integration(trial):
    q = get_estimator("cf", tau=1e300).estimate(trial)
    s = trial.sensors()
    dt = sample_periods(s)
    # integrate_gyro returns q0 at sample 0; the CF applies sample 0's rate as well
    ref = Q.integrate_gyro(Q.mul(tilt_from_acc(s.acc[0]), Q.exp_rotvec(s.gyr[0] * dt[0])), s.gyr, dt)
    assert same_rotation(q, ref) <= 1e-9


def test_cf_with_zero_time_constant_follows_the_accelerometer(trial):
    from imubench.core.metrics import error_angles
    q = get_estimator("cf", tau=0.0).estimate(trial)
    incl = error_angles(q, tilt_from_acc(trial.acc))["inclination"]
    assert np.max(incl) < 1e-7


def test_cf9d_heading_only_from_magnetometer(trial):
    """With the same tilt time constant (τ = 2 s), the 9D CF's inclination is the 6D CF's
    whatever its heading time constant τ_mag (0.05, 0.5, 50 s): the magnetometer never tilts it."""
    from imubench.core.metrics import error_angles
    a = get_estimator("cf", tau=2.0).estimate(trial)
    for tau_mag in (0.05, 0.5, 50.0):
        b = get_estimator("cf9d", tau=2.0, tau_mag=tau_mag).estimate(trial)
        assert np.max(error_angles(a, b)["inclination"]) < 1e-9, f"tau_mag = {tau_mag} s"


def test_vqf_adapters_are_enu():
    """VQF 9D's heading agrees with an ENU TRIAD of a static sensor."""
    tr = _static_zero_gyro(n=3000)
    q = get_estimator("vqf9d").estimate(tr)
    from imubench.core.metrics import error_angles
    assert np.degrees(error_angles(q[-1:], tr.quat_ref[-1:])["total"][0]) < 0.5


def test_quat_from_acc_mag_is_enu():
    q_true = Q.normalize(np.array([0.8, 0.2, -0.3, 0.5]))
    acc = Q.rotate(Q.conj(q_true), [0.0, 0.0, 9.81])
    mag = Q.rotate(Q.conj(q_true), [0.0, 22.0, -40.0])
    assert same_rotation(quat_from_acc_mag(acc, mag), q_true) < 1e-12


def test_broad_initial_quat_uses_columns_as_broad_does():
    """BROAD's quatFromAccMag (earth axes as matrix columns) is the inverse rotation of the
    TRIAD in BROAD's (south, east, up) frame; the adapter returns it in ENU unchanged otherwise."""
    q_true = Q.normalize(np.array([0.9, 0.1, 0.2, -0.3]))
    acc = Q.rotate(Q.conj(q_true), [0.0, 0.0, 9.81])
    mag = Q.rotate(Q.conj(q_true), [0.0, 22.0, -40.0])
    q = conventions.broad_initial_quat(acc, mag)
    assert np.isclose(np.linalg.norm(q), 1.0)
    # the stacked-columns matrix is the transpose of the sensor -> (S, E, U) rotation
    q_seu = Q.mul(Q.from_heading(np.radians(90.0)), q_true)   # ENU -> (S,E,U) is +90° about up
    expected = conventions.nwu_to_enu(Q.conj(q_seu))
    assert same_rotation(q, expected) < 1e-12
