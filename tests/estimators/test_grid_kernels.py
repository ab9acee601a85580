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
    for tr, q in zip(trials, out, strict=True):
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
    for a, b in zip(one, two, strict=True):
        assert a.flags.c_contiguous and np.array_equal(_bits(a[0]), _bits(b[0]))


def test_metric_pass_over_settings_equals_the_per_setting_pass(trials):
    """grid_metrics on a grid kernel's (N, 4, P) output (settings innermost) gives the bits of the
    per-setting pass, with a masked stretch, NaN reference rows and a non-finite setting."""
    from imubench.core.fastmetrics import FAST_METRICS, grid_metrics

    tr = trials[1]
    mask = tr.eval_mask.copy()
    mask[50:400] = False
    ref = tr.quat_ref.copy()
    ref[600:650] = np.nan
    tr = tr.replace(name="masked", eval_mask=mask, quat_ref=ref)
    q = get_estimator("madgwick9d").estimate_grid([tr], GRIDS["madgwick9d"])[0]
    soa = np.array(q.transpose(1, 2, 0))              # (N, 4, P) C-contiguous, as the kernel writes it
    soa[700, 2, 3] = np.nan                            # setting 3: a non-finite estimate
    view = soa.transpose(2, 0, 1)
    assert not view.flags.c_contiguous
    for metrics in (FAST_METRICS, ("inclination", "total_aligned"), ("heading",)):
        fast = grid_metrics(view, tr.quat_ref, tr.eval_mask, metrics)
        ref_pass = grid_metrics(np.ascontiguousarray(view), tr.quat_ref, tr.eval_mask, metrics)
        assert np.array_equal(fast, ref_pass, equal_nan=True), metrics
        assert np.isnan(fast[3]).all() and np.isfinite(fast[0][[FAST_METRICS.index(m) for m in metrics]]).all()
