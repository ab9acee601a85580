"""Models A/B/C: the number of windows per forward pass changes speed only, never the output
(the default batch is 256 windows: docs/performance.md)."""
import numpy as np
import pytest

from imubench.estimators import get_estimator


@pytest.mark.parametrize("name", ["modela", "modelb", "modelc"])
def test_batch_size_does_not_change_the_estimate(synthetic_trials, name):
    tr = synthetic_trials[1]
    n = min(tr.n, 500)
    c = slice(0, n)
    tr = tr.replace(t=tr.t[c], gyr=tr.gyr[c], acc=tr.acc[c], mag=None, quat_ref=tr.quat_ref[c],
                    eval_mask=tr.eval_mask[c])
    assert get_estimator(name).batch_size == 256
    ref = get_estimator(name, batch_size=2048).estimate(tr)        # all windows in one pass
    for b in (256, 97):                                             # the default, and a ragged split
        assert np.max(np.abs(get_estimator(name, batch_size=b).estimate(tr) - ref)) <= 1e-6
