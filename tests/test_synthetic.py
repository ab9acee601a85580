"""The built-in synthetic dataset: deterministic, with ground truth consistent with its sensors."""
import numpy as np
import pytest

import imubench
from imubench.core import quat as Q
from imubench.core.metrics import error_angles
from imubench.datasets.synthetic import INITIAL_REST_S, SEED, SPECS, generate_trial


def test_at_least_12_trials_of_30_to_120_s_at_the_required_rates(synthetic_trials):
    assert len(synthetic_trials) >= 12
    assert all(29.9 <= t.duration <= 120.01 for t in synthetic_trials)
    rates = {round(t.fs) for t in synthetic_trials}
    assert {50, 100, 200, 286} <= rates
    kinds = {tag for t in synthetic_trials for tag in t.tags}
    assert {"static", "rotation", "translation", "combined", "breaks", "slow", "fast", "mag_disturbance"} <= kinds


def test_generation_is_deterministic():
    """Two generations give the same trials (content hashes); generation speed is not tested here."""
    a = imubench.load_dataset("synthetic")
    b = imubench.load_dataset("synthetic")
    assert len(a) == len(b) == len(SPECS)
    assert all(x.fingerprint() == y.fingerprint() for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("index", range(len(SPECS)))
def test_noise_free_gyro_integration_reproduces_the_reference(index):
    trial = generate_trial(SPECS[index], SEED + index, noise_free=True)
    q = Q.integrate_gyro(trial.quat_ref[0], trial.gyr, 1.0 / trial.fs)
    assert np.degrees(np.max(error_angles(q, trial.quat_ref)["total"])) < 1e-6


@pytest.mark.parametrize("index", [0, 4, 7])
def test_noise_free_accelerometer_is_gravity_plus_motion(index):
    trial = generate_trial(SPECS[index], SEED + index, noise_free=True)
    rest = trial.t < INITIAL_REST_S - 0.01
    up = Q.rotate(trial.quat_ref[rest], trial.acc[rest])
    assert np.allclose(up, [0, 0, 9.81], atol=1e-9)
    mag_earth = Q.rotate(trial.quat_ref, trial.mag)
    assert np.allclose(mag_earth[:, 1] > 0, True)  # north component positive (ENU, no disturbance)


def test_noise_and_bias_are_applied_as_specified():
    i = 0  # static trial: the gyro mean is the bias
    noisy = generate_trial(SPECS[i], SEED + i)
    clean = generate_trial(SPECS[i], SEED + i, noise_free=True)
    np.testing.assert_array_equal(noisy.quat_ref, clean.quat_ref)
    bias = np.array(noisy.meta["gyr_bias_rad_s"])
    assert np.allclose(noisy.gyr.mean(axis=0), bias, atol=3 * SPECS[i].sensor.gyr_noise / np.sqrt(noisy.n) + 1e-12)
    assert np.std(noisy.gyr - clean.gyr - bias) == pytest.approx(SPECS[i].sensor.gyr_noise, rel=0.05)


def test_madgwick_6d_slow_rotation_inclination_below_2_degrees(synthetic_trials):
    trial = next(t for t in synthetic_trials if t.name == "slow_rotation_100hz")
    m = imubench.evaluate(trial, imubench.get_estimator("madgwick").estimate(trial))
    assert m["inclination"] < 2.0


def test_floors_are_worse_than_madgwick_on_combined_motion(synthetic_trials):
    trial = next(t for t in synthetic_trials if t.name == "combined_100hz")
    res = {n: imubench.evaluate(trial, imubench.get_estimator(n).estimate(trial))["inclination"]
           for n in ("gyro", "acc", "madgwick")}
    assert res["madgwick"] < res["gyro"] and res["madgwick"] < res["acc"]


def test_splits():
    ds = imubench.datasets.get_dataset("synthetic")
    assert set(ds.trials("train")).isdisjoint(ds.trials("test"))
    assert sorted(ds.trials("train") + ds.trials("test")) == sorted(ds.trial_names())
