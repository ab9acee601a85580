"""The lock-step grid kernels (settings innermost) give bit for bit what one estimate() per
setting gives, for every setting of a grid with distinct parameters, on several trials in one
call, including exact-zero accelerometer and magnetometer samples (the skipped corrections)."""
import numpy as np
import pytest

from imubench.estimators import get_estimator

GRIDS = {
    "madgwick": [{"beta": b} for b in (0.0, 0.01, 0.033, 0.1, 0.3, 1.0, 2.5)],
    "madgwick9d": [{"beta": b, "legacy_c": lc} for b in (0.01, 0.1, 0.7) for lc in (False, True)],
    "mahony": [{"kp": kp, "ki": ki} for kp in (0.0, 0.5, 3.0) for ki in (0.0, 0.05)],
    "mahony9d": [{"kp": kp, "ki": ki} for kp in (0.2, 1.0, 4.0) for ki in (0.0, 0.02)],
}


def _bits(a):
    return np.ascontiguousarray(a).view(np.int64)


@pytest.fixture(scope="module")
def trials(synthetic_trials):
    picked = [synthetic_trials[i] for i in (0, 3, 7)]
    tr = picked[1]
    acc, mag = tr.acc.copy(), tr.mag.copy()
    acc[100:110] = 0.0                        # exact-zero accelerometer: no correction
    mag[200:230] = 0.0                        # exact-zero magnetometer: the 6D step
    return picked + [tr.replace(name="zeros", acc=acc, mag=mag)]


@pytest.mark.parametrize("name", sorted(GRIDS))
def test_grid_kernel_equals_one_estimate_per_setting(trials, name):
    est = get_estimator(name)
    assert est.grid_kernel is not None
    settings = GRIDS[name]
    out = est.estimate_grid(trials, settings)
    for tr, q in zip(trials, out):
        assert q.shape == (len(settings), tr.n, 4)
        rows = [est.clone(**s).estimate(tr) for s in settings]
        for p, row in enumerate(rows):
            assert np.array_equal(_bits(q[p]), _bits(row)), (name, tr.key, settings[p])
        # the parameters reach the kernel per setting: no two settings give the same estimate
        assert len({r.tobytes() for r in rows}) == len(rows)


def test_a_one_setting_grid_takes_the_scalar_kernel_and_agrees(trials):
    est = get_estimator("madgwick")
    one = est.estimate_grid(trials[:2], [{"beta": 0.2}])
    two = est.estimate_grid(trials[:2], [{"beta": 0.2}, {"beta": 0.05}])
    for a, b in zip(one, two):
        assert a.flags.c_contiguous and np.array_equal(_bits(a[0]), _bits(b[0]))
