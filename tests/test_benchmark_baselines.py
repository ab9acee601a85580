"""The previous code paths kept in benchmarks/baselines.py compute what the library computes, so
the speed-ups that bench_speed reports compare the same work."""
import numpy as np
import pytest

import imubench
from imubench.core import quat as Q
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
    assert np.max(np.abs(a - b)) <= 1e-12


@pytest.mark.parametrize("name", ["ekf", "ekf9d"])
def test_array_ekf_baseline_equals_the_kernel(name):
    """Today's scalar-step kernel computes what the array kernel it replaced computes, over several
    trials and settings in one call, exact-zero accelerometer and magnetometer samples included:
    to rounding (the covariance update is the same Joseph form, multiplied out; 1e-13 measured)."""
    from benchmarks.baselines import ekf_kernel_arrays

    trials = imubench.load_dataset("synthetic")[:4]
    acc, mag = trials[1].acc.copy(), trials[1].mag.copy()
    acc[100:103] = 0.0
    mag[200:204] = 0.0
    trials[1] = trials[1].replace(acc=acc, mag=mag)
    est = imubench.get_estimator(name)
    settings = [est.get_params(), {**est.get_params(), "gyr_noise": 0.02, "bias_noise": 1e-3, "acc_noise": 0.2,
                                   "bias_sigma0": 0.05}]
    n = sum(t.n for t in trials)
    mag = np.concatenate([t.mag for t in trials]) if est.use_mag else np.zeros((0, 3))
    q0 = np.stack([np.stack([initial_attitude(t.sensors(), est.use_mag) for t in trials])] * len(settings))
    args = (np.concatenate([t.gyr for t in trials]), np.concatenate([t.acc for t in trials]), mag,
            np.concatenate([sample_periods(t.sensors()) for t in trials]),
            np.concatenate([[0], np.cumsum([t.n for t in trials])]).astype(np.int64), q0,
            np.array([est.kernel_row(p) for p in settings]))
    a, b = np.empty((len(settings), n, 4)), np.empty((len(settings), n, 4))
    ekf_kernel_arrays(*args, a)
    est.kernel(*args, b)
    assert np.all(np.isfinite(b)) and np.max(np.abs(a - b)) <= 1e-11


@pytest.mark.parametrize("nz", [1, 3])
def test_joseph_helper_equals_the_dense_update(nz):
    """The array kernel's shared Joseph-form helper equals the dense textbook update."""
    from benchmarks.baselines import _joseph_arrays

    rng = np.random.default_rng(nz)
    A = rng.normal(size=(7, 7))
    P = A @ A.T + np.eye(7)
    K = rng.normal(size=(7, 3))
    H = np.zeros((3, 4))
    H[:nz] = rng.normal(size=(nz, 4))
    x = np.r_[rng.normal(size=4), rng.normal(size=3) * 1e-3]
    y = np.r_[rng.normal(size=nz), np.zeros(3 - nz)]
    r = 0.37
    Hf = np.zeros((nz, 7))
    Hf[:, :4] = H[:nz]
    Kf = K[:, :nz]
    I_KH = np.eye(7) - Kf @ Hf
    P_want = I_KH @ P @ I_KH.T + r * Kf @ Kf.T
    x_want = x + Kf @ y[:nz]
    x_want[:4] /= np.linalg.norm(x_want[:4])
    xs, Ps = x.copy(), P.copy()
    _joseph_arrays(xs, Ps, K, H, nz, r, y, np.zeros((7, 4)), np.zeros((7, 7)))
    assert np.allclose(Ps, P_want, rtol=1e-13, atol=1e-13) and np.array_equal(Ps, Ps.T)
    assert np.allclose(xs, x_want, rtol=1e-14, atol=1e-15)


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


def test_model_c_baseline_is_the_training_time_network():
    """benchmarks.baselines.modelc_before runs Model C with torch's channels-first Conv1d: with
    gradient the same ops as the network (training is unchanged), and the estimators agree to
    float32 rounding without gradient (the channels-last convolutions sum in another order):
    within 1e-6 below 85° of pitch, within 1e-5 above, where the yaw-free head amplifies rounding
    (docs/performance.md; the 1 s-window weights of 2026-12-23 reached 1.7e-6 at 87° here, the 2 s
    derotated ones 4.8e-7)."""
    pytest.importorskip("torch")
    import torch

    from benchmarks.baselines import modelc_before
    from imubench.estimators.learned.networks import ChannelsLastConv1d

    now = imubench.get_estimator("modelc", device="cpu", stride=3)
    before = modelc_before(now)
    assert before.get_params() == now.get_params()
    assert any(isinstance(m, ChannelsLastConv1d) for m in now._net().modules())
    assert not any(isinstance(m, ChannelsLastConv1d) for m in before._net().modules())
    g = torch.Generator().manual_seed(0)
    acc, gyr, fs = torch.randn(4, 100, 3, generator=g), torch.randn(4, 100, 3, generator=g), torch.full((4,), 100.0)
    assert torch.equal(before._net()(acc, gyr, fs), now._net()(acc, gyr, fs))     # with gradient: the same ops
    tr = imubench.load_dataset("synthetic", trials="slow_rotation_100hz")[0]
    q_before, q_now = before.estimate(tr), now.estimate(tr)
    diff = np.max(np.abs(q_before - q_now), axis=1)
    pitch = np.degrees(np.arcsin(np.clip(-Q.to_matrix(q_now)[:, 2, 0], -1.0, 1.0)))   # ZYX pitch
    steep = np.abs(pitch) >= 85.0
    assert (~steep).sum() > 0.9 * len(diff)   # the 2 s derotated weights stay below 85° here (max 84.5°)
    assert diff[~steep].max() <= 1e-6 and diff.max() <= 1e-5
