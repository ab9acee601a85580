"""The derotated GRU's input: causal exponential averages of the gyroscope-derotated accelerometer."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, lfilter, lfilter_zi

from imubench.core import quat as Q
from imubench.estimators.learned.averages import AVERAGE_TAUS, derotated_averages
from imubench.estimators.learned.windows import gyro_frame

GRAVITY = np.array([0.0, 0.0, 9.81])


def _rotating(n=3000, fs=200.0, seed=0):
    """A sensor turning at a varying rate whose accelerometer reads exactly gravity (no noise)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    gyr = np.stack([np.sin(1.3 * t + k) * (1.0 + k) for k in range(3)], axis=1) + 0.05 * rng.normal(size=(n, 3))
    q = Q.integrate_gyro(Q.from_axis_angle(np.array([1.0, 2.0, 0.5]), 0.7), gyr, 1.0 / fs)
    acc = Q.rotate(Q.conj(q), GRAVITY)                    # specific force of gravity in the sensor frame
    return acc, gyr, 1.0 / fs, q


@pytest.mark.parametrize("order", [1, 2])
def test_a_sensor_turning_in_gravity_averages_to_its_gravity(order):
    """Gravity is the same vector in every frame: derotated, its average is itself at every sample
    (the rotation between samples is exactly the gyroscope's, as integrate_gyro defines it)."""
    acc, gyr, dt, _ = _rotating()
    avg, _ = derotated_averages(acc, gyr, dt, order=order)
    assert avg.shape == (len(acc), len(AVERAGE_TAUS), 3)
    # the second-order recursion at 16 s and 200 Hz (poles within 1e-4 of 1) carries rounding further
    np.testing.assert_allclose(avg, np.repeat(acc[:, None, :], len(AVERAGE_TAUS), axis=1), rtol=0,
                               atol=1e-9 if order == 1 else 1e-8)
    raw = lfilter([0.1], [1, -0.9], acc, axis=0, zi=0.9 * acc[:1])[0]   # an average that is not derotated
    assert np.abs(raw - acc).max() > 1.0


def test_equals_averaging_in_the_gyroscope_frame():
    """An independent route, constant dt: turn the accelerometer into the gyroscope's own frame
    (gyro_frame), low-pass it there with scipy's lfilter, turn it back into each sample's frame."""
    rng = np.random.default_rng(3)
    acc, gyr, dt, _ = _rotating(seed=1)
    acc = acc + rng.normal(scale=2.0, size=acc.shape)          # linear acceleration and noise
    acc_g, q_g = gyro_frame(acc, gyr, dt)
    avg, last = derotated_averages(acc, gyr, dt, taus=(0.3, 5.0))
    for j, tau in enumerate((0.3, 5.0)):
        a = 1.0 - np.exp(-dt / tau)
        m, _ = lfilter([a], [1.0, -(1.0 - a)], acc_g, axis=0, zi=(1.0 - a) * acc_g[:1])
        np.testing.assert_allclose(avg[:, j], Q.rotate(Q.conj(q_g), m), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(last, avg[-1])


def test_second_order_equals_butterworth_in_the_gyroscope_frame():
    """order=2, the same independent route: scipy's second-order Butterworth (cut-off
    sqrt(2)/(2 pi tau), lfilter from its steady state) in the gyroscope's frame, turned back."""
    rng = np.random.default_rng(6)
    acc, gyr, dt, _ = _rotating(seed=4)
    acc = acc + rng.normal(scale=2.0, size=acc.shape)
    acc_g, q_g = gyro_frame(acc, gyr, dt)
    taus = (0.3, 3.0)
    avg, last = derotated_averages(acc, gyr, dt, taus=taus, order=2)
    assert last.shape == (2, 12)
    for j, tau in enumerate(taus):
        b, a = butter(2, np.sqrt(2) / (2 * np.pi * tau), fs=1 / dt)
        m, _ = lfilter(b, a, acc_g, axis=0, zi=lfilter_zi(b, a)[:, None] * acc_g[:1])
        np.testing.assert_allclose(avg[:, j], Q.rotate(Q.conj(q_g), m), rtol=0, atol=1e-9)
        np.testing.assert_array_equal(last[j, :3], avg[-1, j])
        np.testing.assert_allclose(last[j, 6:9], acc[-1], atol=1e-12)
    first, _ = derotated_averages(acc, gyr, dt, taus=taus)
    assert np.abs(first - avg).max() > 0.1  # another filter than the exponential average


@pytest.mark.parametrize("order", [1, 2])
def test_state_carries_over_and_dt_may_vary(order):
    rng = np.random.default_rng(4)
    acc, gyr, _, _ = _rotating(n=500, seed=2)
    acc = acc + rng.normal(size=acc.shape)
    dt = rng.uniform(0.003, 0.007, size=len(acc))
    whole, last = derotated_averages(acc, gyr, dt, order=order)
    a, s = derotated_averages(acc[:123], gyr[:123], dt[:123], order=order)
    b, s2 = derotated_averages(acc[123:], gyr[123:], dt[123:], state=s, order=order)
    np.testing.assert_array_equal(np.concatenate([a, b]), whole)
    np.testing.assert_array_equal(s2, last)
    static, _ = derotated_averages(np.tile([0.3, -0.2, 9.8], (50, 1)), np.zeros((50, 3)), 0.01, order=order)
    np.testing.assert_allclose(static, np.tile([0.3, -0.2, 9.8], (50, 6, 1)), rtol=0,
                               atol=1e-12 if order == 1 else 1e-10)


@pytest.mark.parametrize("order", [1, 2])
def test_a_turned_sensor_sees_turned_averages(order):
    rng = np.random.default_rng(5)
    acc, gyr, dt, _ = _rotating(n=800, seed=3)
    acc = acc + rng.normal(size=acc.shape)
    r = Q.from_axis_angle(np.array([0.2, -1.0, 0.4]), 1.1)
    turned, _ = derotated_averages(Q.rotate(Q.conj(r), acc), Q.rotate(Q.conj(r), gyr), dt, order=order)
    plain, _ = derotated_averages(acc, gyr, dt, order=order)
    np.testing.assert_allclose(turned, Q.rotate(Q.conj(r), plain), rtol=0, atol=1e-9)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="positive"):
        derotated_averages(np.zeros((3, 3)), np.zeros((3, 3)), 0.01, taus=(1.0, 0.0))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        derotated_averages(np.zeros((3, 2)), np.zeros((3, 2)), 0.01)
    for bad in (3, True, "2"):
        with pytest.raises(ValueError, match="order must be 1 or 2"):
            derotated_averages(np.zeros((3, 3)), np.zeros((3, 3)), 0.01, order=bad)
