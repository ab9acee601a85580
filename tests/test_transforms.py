"""Trial transforms: resampling keeps the truth, sensor errors appear by the requested amount."""
import numpy as np
import pytest

from imubench.core import quat as Q
from imubench.core.metrics import error_angles
from imubench.datasets.synthetic import SEED, SPECS, generate_trial
from imubench.transforms import TransformError, apply_transforms, parse_transform


def clean(i=2):  # slow_rotation_100hz, noise-free
    return generate_trial(SPECS[i], SEED + i, noise_free=True)


@pytest.mark.parametrize("rate", [50.0, 200.0, 285.714])
def test_resampled_noise_free_trial_still_matches_its_ground_truth(rate):
    tr = apply_transforms(clean(), [f"rate={rate}"])
    assert tr.fs == pytest.approx(rate, rel=1e-3) and tr.uniform
    assert tr.duration == pytest.approx(clean().duration, abs=2 / rate)
    inner = slice(int(rate), -int(rate))  # polyphase filters need a second at each end
    q = Q.integrate_gyro(tr.quat_ref[inner][0], tr.gyr[inner], 1.0 / tr.fs)
    err = np.degrees(error_angles(q, tr.quat_ref[inner])["total"])
    assert np.max(err) < 0.5
    # the earth-frame specific force (gravity + motion) is the original one at the new times
    orig = clean()
    force = Q.rotate(orig.quat_ref, orig.acc)
    expected = np.stack([np.interp(tr.t, orig.t, force[:, k]) for k in range(3)], axis=1)
    got = Q.rotate(tr.quat_ref, tr.acc)
    assert np.max(np.abs(got[inner] - expected[inner])) < 0.02  # m/s²


def test_added_bias_shows_up_in_the_gyro_mean():
    base = clean(0)  # static trial: noise-free gyro is zero
    tr = apply_transforms(base, ["gyro_bias=0.5deg/s"])
    np.testing.assert_allclose(np.abs(tr.gyr.mean(axis=0) - base.gyr.mean(axis=0)), np.radians(0.5), rtol=1e-12)
    acc = apply_transforms(base, ["acc_bias=0.1m/s2"])
    np.testing.assert_allclose(np.abs(acc.acc.mean(axis=0) - base.acc.mean(axis=0)), 0.1, rtol=1e-9)
    assert tr.meta["transforms"] == ["gyro_bias=0.5deg/s"]


def test_noise_has_the_requested_std_and_is_seeded():
    base = clean()
    a = apply_transforms(base, ["gyro_noise=0.02"])
    b = apply_transforms(base, ["gyro_noise=0.02"])
    np.testing.assert_array_equal(a.gyr, b.gyr)
    assert np.std(a.gyr - base.gyr) == pytest.approx(0.02, rel=0.03)


def test_clip_drop_jitter_and_disturbance():
    base = clean(4)  # fast rotation
    clipped = apply_transforms(base, ["gyro_clip=100deg/s"])
    assert np.max(np.abs(clipped.gyr)) == pytest.approx(np.radians(100))
    dropped = apply_transforms(base, ["drop=0.1"])
    assert 0.1 <= 1 - dropped.n / base.n < 0.12 and not dropped.uniform
    assert np.all(np.isin(dropped.t, base.t))
    jit = apply_transforms(base, ["jitter=1ms"])
    assert np.all(np.diff(jit.t) > 0) and 0 < np.std(jit.t - base.t) < 2e-3
    dist = apply_transforms(base, ["mag_disturbance=50uT"])
    d = np.linalg.norm(dist.mag - base.mag, axis=1)
    assert np.isclose(d.max(), 50.0) and (d > 0).mean() == pytest.approx(0.2, abs=0.01)


def test_transforms_compose():
    tr = apply_transforms(clean(), ["rate=50", "gyro_bias=0.01"])
    assert tr.fs == pytest.approx(50) and tr.meta["transforms"] == ["rate=50", "gyro_bias=0.01"]


@pytest.mark.parametrize("spec, match", [("rate", "NAME=VALUE"), ("speed=3", "unknown transform"),
                                         ("gyro_bias=1furlong", "unit"), ("rate=-5", "positive"),
                                         ("drop=0.95", "90 %")])
def test_bad_specs(spec, match):
    with pytest.raises(TransformError, match=match):
        parse_transform(spec)


def test_copy_is_a_no_op():
    base = clean()
    tr = apply_transforms(base, ["copy=3"])
    assert tr.fingerprint() == base.fingerprint() and tr.meta["transforms"] == ["copy=3"]


def test_acc_in_g_is_the_unit_g_not_the_local_gravity():
    """``g`` converts by standard gravity (9.80665 m/s², exact), like a data sheet."""
    assert parse_transform("acc_bias=1g") == ("acc_bias", 9.80665)
    assert parse_transform("acc_noise=0.01g") == ("acc_noise", pytest.approx(0.0980665, rel=1e-15))
