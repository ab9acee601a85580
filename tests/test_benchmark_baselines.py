"""The previous code paths kept in benchmarks/baselines.py compute what the library computes, so
the speed-ups that bench_speed reports compare the same work."""
import numpy as np
import pytest

import imubench
from imubench.estimators.classical._common import initial_attitude, sample_periods


@pytest.mark.parametrize("name", ["ekf", "ekf9d"])
def test_dense_ekf_baseline_equals_the_kernel(name):
    from benchmarks.baselines import ekf_kernel_dense

    tr = imubench.load_dataset("synthetic", trials="slow_rotation_100hz")[0]
    est = imubench.get_estimator(name)
    mag = tr.mag if est.use_mag else np.zeros((0, 3))
    q0 = initial_attitude(tr.sensors(), est.use_mag)[None, None]
    args = (tr.gyr, tr.acc, mag, sample_periods(tr.sensors()), np.array([0, tr.n]), q0,
            np.array([est.kernel_row(est.get_params())]))
    a, b = np.empty((1, tr.n, 4)), np.empty((1, tr.n, 4))
    ekf_kernel_dense(*args, a)
    est.kernel(*args, b)
    assert np.max(np.abs(a - b)) <= (0.0 if name == "ekf" else 1e-12)


def test_model_a_baseline_is_the_training_time_network():
    """benchmarks.baselines.modela_before runs Model A as before (grouped convolution, torch's Mish):
    exactly the network's training-time path, and the estimator's output to float32 rounding."""
    pytest.importorskip("torch")
    import torch

    from benchmarks.baselines import modela_before

    now = imubench.get_estimator("modela", device="cpu", stride=3)
    before = modela_before(now)
    assert before.get_params() == now.get_params()
    g = torch.Generator().manual_seed(0)
    acc, gyr, fs = torch.randn(4, 100, 3, generator=g), torch.randn(4, 100, 3, generator=g), torch.full((4,), 100.0)
    assert torch.equal(before._net()(acc, gyr, fs), now._net()(acc, gyr, fs))     # with gradient: the same ops
    tr = imubench.load_dataset("synthetic", trials="slow_rotation_100hz")[0]
    assert np.max(np.abs(before.estimate(tr) - now.estimate(tr))) <= 1e-6
