"""Windows, edge padding and strided slerp interpolation."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from imubench.core import quat as Q
from imubench.estimators.learned.windows import (
    derotate_windows,
    gyro_frame,
    interpolate_strided,
    network_signals,
    pad_edges,
    strided_targets,
    window_indices,
    window_split,
    window_view,
)


def test_window_split_default_is_49_past_50_ahead():
    assert window_split(100) == (49, 50)
    assert window_split(101) == (50, 50)


def test_window_view_equals_index_windows_with_edges():
    x = np.arange(30, dtype=float)[:, None] * np.array([1.0, 10.0])
    view = window_view(torch.from_numpy(pad_edges(x, 10)), 10).numpy()
    assert view.shape == (30, 10, 2)
    idx = window_indices(30, 10, np.arange(30))
    np.testing.assert_array_equal(view, x[idx])
    past, look = window_split(10)
    np.testing.assert_array_equal(view[12, :, 0], np.arange(12 - past, 12 + look + 1))
    np.testing.assert_array_equal(view[0, :past, 0], 0.0)        # first sample repeated
    np.testing.assert_array_equal(view[-1, past:, 0], 29.0)      # last sample repeated


def test_strided_targets_include_both_ends():
    np.testing.assert_array_equal(strided_targets(10, 4), [0, 4, 8, 9])
    np.testing.assert_array_equal(strided_targets(9, 4), [0, 4, 8])
    np.testing.assert_array_equal(strided_targets(1, 4), [0])
    with pytest.raises(ValueError):
        strided_targets(10, 0)


def test_interpolation_exact_at_targets_and_slerp_between():
    targets = np.array([0, 4, 8, 9])
    angles = np.radians([0.0, 40.0, 80.0, 90.0])
    qt = Q.from_axis_angle(np.tile([0, 1.0, 0], (4, 1)), angles)
    q = interpolate_strided(targets, qt * np.array([[1], [-1], [1], [1]]), 10)  # a sign flip in between
    assert q.shape == (10, 4)
    _, ang = Q.to_axis_angle(q)
    np.testing.assert_allclose(np.degrees(ang), [0, 10, 20, 30, 40, 50, 60, 70, 80, 90], atol=1e-9)
    np.testing.assert_allclose(interpolate_strided(np.array([0]), qt[:1], 3), np.repeat(qt[:1], 3, axis=0))


def test_resample_signal_keeps_a_band_limited_signal_and_its_clock():
    from imubench.estimators.learned.windows import resample_signal
    fs = 2000.0 / 7.0                                      # BROAD's 285.714 Hz
    t = np.arange(5000) / fs
    x = np.stack([np.sin(2 * np.pi * 1.3 * t), np.cos(2 * np.pi * 4.0 * t), 9.81 + 0 * t], axis=1)
    y, fs_out = resample_signal(x, fs, 100.0)
    assert fs_out == pytest.approx(100.0, rel=1e-12) and len(y) == 4999 * 7 // 20 + 1
    tj = np.arange(len(y)) / fs_out
    ref = np.stack([np.sin(2 * np.pi * 1.3 * tj), np.cos(2 * np.pi * 4.0 * tj), 9.81 + 0 * tj], axis=1)
    inner = slice(20, -20)                                  # away from the padded ends
    assert np.max(np.abs(y[inner] - ref[inner])) < 2e-3
    assert tj[-1] <= t[-1] + 1e-12


def test_from_resampled_slerps_back_onto_the_trial_clock():
    from imubench.core import quat as Q
    from imubench.estimators.learned.windows import from_resampled
    fs_out = 50.0
    tj = np.arange(101) / fs_out                            # 2 s at 50 Hz
    rot = lambda tt: Q.from_axis_angle(np.array([1.0, 0.0, 0.0]), 0.5 * tt)   # 0.5 rad/s about x
    t = 0.3 + np.arange(571) / 285.714                      # the trial's own clock, starting at 0.3 s
    q = from_resampled(rot(tj), fs_out, t)
    assert q.shape == (571, 4)
    assert np.max(np.abs(np.abs(np.sum(q * rot(t - t[0]), axis=1)) - 1)) < 1e-12


def _rotating_sensor(fs=100.0, n=3000, seed=1):
    """A sensor turning at ~2 rad/s per axis, no linear acceleration, ideal readings."""
    rng = np.random.default_rng(seed)
    gyr = rng.normal(size=(n, 3)) * 2.0
    q = Q.integrate_gyro(Q.normalize(rng.normal(size=4)), gyr, 1 / fs)
    return q, Q.rotate(Q.conj(q), np.array([0.0, 0.0, 9.81])), gyr


def test_derotated_window_is_the_target_samples_gravity_at_every_row():
    """Without linear acceleration every row of a derotated window, edge-padded rows included, is the
    gravity the target sample's sensor frame sees (numpy in float64; torch in float32)."""
    q, acc, gyr = _rotating_sensor()
    acc_g, q_g = gyro_frame(acc, gyr, 0.01)
    targets = np.array([0, 20, 1234, 2980, 2999])
    idx = window_indices(len(acc), 100, targets)
    want = Q.rotate(Q.conj(q[targets]), np.array([0.0, 0.0, 9.81]))[:, None, :]
    assert np.max(np.abs(derotate_windows(acc_g[idx], q_g[targets]) - want)) < 1e-10
    as_torch = derotate_windows(torch.from_numpy(acc_g[idx]).float(), q_g[targets])
    assert as_torch.dtype == torch.float32 and np.max(np.abs(as_torch.double().numpy() - want)) < 1e-5
    # the raw window is smeared by the rotation (what derotation removes)
    assert np.max(np.abs(acc[idx] - want)) > 1.0


def test_network_signals_derotate_before_resampling():
    """derotate=False, native rate: the signals as given. With derotate and an input rate the frame
    follows the resampled clock, so that derotated resampled windows are still the target's gravity
    (to the resampling filter's ripple)."""
    q, acc, gyr = _rotating_sensor(fs=200.0, n=6000)
    a, g, fs, frame = network_signals(acc, gyr, 200.0, 0.005, 0.0, False)
    assert a is acc and g is gyr and fs == 200.0 and frame is None
    a, g, fs, frame = network_signals(acc, gyr, 200.0, 0.005, 50.0, True)
    assert fs == pytest.approx(50.0) and len(a) == len(g) == len(frame) == 1500
    targets = np.arange(200, 1300, 97)
    idx = window_indices(len(a), 100, targets)
    want = Q.rotate(Q.conj(q[targets * 4]), np.array([0.0, 0.0, 9.81]))[:, None, :]
    assert np.max(np.abs(derotate_windows(a[idx], frame[targets]) - want)) < 0.05
