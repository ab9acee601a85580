"""Models A, B, C and the GRU: shapes, unit-norm yaw-free outputs, gradient flow, train/eval behaviour."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from imubench.core import quat as Q
from imubench.estimators.learned.declarations import learned_model_names
from imubench.estimators.learned.networks import build_network

WINDOW_ARCHS = ["modela", "modelb", "modelc"]


def _window_batch(b=6, n=20, seed=0):
    g = torch.Generator().manual_seed(seed)
    acc = torch.randn(b, n, 3, generator=g) + torch.tensor([0.0, 0.0, 9.81])
    gyr = torch.randn(b, n, 3, generator=g)
    fs = torch.tensor([50.0, 100.0, 200.0, 285.714, 100.0, 50.0])[:b]
    return acc, gyr, fs


@pytest.mark.parametrize("arch", WINDOW_ARCHS)
def test_window_net_output_unit_yawfree(arch, tiny):
    net = build_network(arch, **tiny[arch]).eval()
    q = net(*_window_batch()).detach().double().numpy()
    assert q.shape == (6, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(Q.heading(q), 0.0, atol=1e-5)


@pytest.mark.parametrize("arch", sorted(learned_model_names()))
def test_gradient_reaches_every_parameter(arch, tiny):
    torch.manual_seed(0)
    net = build_network(arch, **tiny[arch]).train()
    if arch in ("gru", "grucf"):
        acc, gyr, _ = _window_batch()
        q, _ = net(acc, gyr, torch.full((6, 20), 0.01))
        loss = (1 - q[..., 0]).mean() + q[..., 1].mean()
    else:
        q = net(*_window_batch())
        loss = (1 - q[:, 0]).mean() + q[:, 1].mean()
    loss.backward()
    for name, p in net.named_parameters():
        assert p.grad is not None, f"{arch}: no gradient for {name}"
        assert torch.isfinite(p.grad).all(), f"{arch}: non-finite gradient for {name}"
        assert p.grad.abs().sum() > 0, f"{arch}: zero gradient for {name}"


@pytest.mark.parametrize("arch", WINDOW_ARCHS)
def test_noise_and_dropout_only_in_training(arch, tiny):
    cfg = dict(tiny[arch], noise_std=0.25)
    if "dropout" in cfg:
        cfg["dropout"] = 0.2
    net = build_network(arch, **cfg)
    batch = _window_batch()
    net.eval()
    assert torch.equal(net(*batch), net(*batch))
    net.train()
    assert not torch.equal(net(*batch), net(*batch))


@pytest.mark.parametrize("arch", WINDOW_ARCHS)
def test_window_length_checked(arch, tiny):
    net = build_network(arch, **tiny[arch])
    acc, gyr, fs = _window_batch(n=21)
    with pytest.raises(ValueError, match="expected acc and gyr of shape"):
        net(acc, gyr, fs)


@pytest.mark.parametrize("arch", WINDOW_ARCHS)
def test_default_widths_are_the_authors_code(arch):
    net = build_network(arch)
    cfg = net.config()
    assert cfg["window"] == 100 and cfg["noise_std"] == 0.25
    if arch == "modela":
        assert (cfg["filters"], cfg["kernel"], cfg["lstm"], cfg["dense"], cfg["pool"]) == (128, 11, 128, 256, 3)
        assert net.out.in_features == 33 * 256 + 100 * 256 + 256
    if arch == "modelb":
        assert (cfg["lstm"], cfg["dense"]) == (50, 256) and net.conc_dense[0].in_features == 6 * 100 * 100
    if arch == "modelc":
        assert (cfg["filters"], cfg["lstm"], cfg["dense"]) == (128, 128, 256)
        assert net.hidden[0].in_features == 33 * 128 + 256 + 100 * 256


@pytest.mark.parametrize("derotate,avg_order", [(False, 1), (True, 1), (True, 2)])
def test_gru_streaming_equals_full_sequence(tiny, derotate, avg_order):
    torch.manual_seed(1)
    net = build_network("gru", **tiny["gru"], derotate=derotate, avg_order=avg_order).eval()
    acc, gyr, _ = _window_batch(b=2, n=20)
    dt = torch.full((2, 20), 0.005)
    full, _ = net(acc, gyr, dt)
    state, parts = None, []
    for k in range(20):  # one sample at a time
        q, state = net(acc[:, k:k + 1], gyr[:, k:k + 1], dt[:, k:k + 1], state)
        parts.append(q)
    torch.testing.assert_close(torch.cat(parts, dim=1), full, rtol=0, atol=1e-6)
    assert full.shape == (2, 20, 4)
    np.testing.assert_allclose(Q.heading(full.detach().double().numpy()), 0.0, atol=1e-5)


def test_derotated_gru_sees_the_averages(tiny):
    """derotate=1 adds the derotated averages (numpy reference) as inputs: the network's first
    layer gets them, its state carries them, and a string flag is refused."""
    from imubench.estimators.learned.averages import AVERAGE_TAUS, derotated_averages
    torch.manual_seed(3)
    net = build_network("gru", **tiny["gru"], derotate=1).eval()
    assert net.gru.input_size == 7 + 3 * len(AVERAGE_TAUS) and net.config()["taus"] == list(AVERAGE_TAUS)
    acc, gyr, _ = _window_batch(b=2, n=20)
    dt = torch.full((2, 20), 0.005)
    seen = []
    net.gru.register_forward_hook(lambda m, inp, out: seen.append(inp[0]))
    _, (h, g) = net(acc, gyr, dt)
    ref, last = derotated_averages(acc[1].double().numpy(), gyr[1].double().numpy(), 0.005)
    np.testing.assert_allclose(seen[0][1, :, 7:].numpy(), ref.reshape(20, -1) / 9.81, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(g[1].numpy(), last, rtol=0, atol=1e-6)
    assert h.shape == (2, tiny["gru"]["layers"], tiny["gru"]["hidden"]) and g.dtype == torch.float64
    plain = build_network("gru", **tiny["gru"])
    assert plain.gru.input_size == 7 and "derotate" not in plain.config()
    with pytest.raises(ValueError, match="derotate must be 0 or 1"):
        build_network("gru", **tiny["gru"], derotate="false")
    with pytest.raises(ValueError, match="needs derotate=1"):
        build_network("gru", **tiny["gru"], skip=1)
    with pytest.raises(ValueError, match="needs derotate=1"):
        build_network("gru", **tiny["gru"], blend=1)
    with pytest.raises(ValueError, match="choose one"):
        build_network("gru", **tiny["gru"], derotate=1, skip=1, blend=1)


def test_gru_avg_order_2_feeds_butterworth_low_passes(tiny):
    """avg_order=2: the inputs are derotated_averages(order=2) (scipy-tested), the state carries
    their (K, 12) filter state, burn-in (gru_advance) continues it as the network would, and
    avg_order is checked and kept in the config."""
    from imubench.estimators.learned.averages import AVERAGE_TAUS, derotated_averages
    from imubench.estimators.learned.models import gru_advance
    torch.manual_seed(5)
    net = build_network("gru", **tiny["gru"], derotate=1, blend=1, avg_order=2).eval()
    assert net.config()["avg_order"] == 2 and "avg_order" not in build_network("gru", **tiny["gru"]).config()
    acc, gyr, _ = _window_batch(b=2, n=30)
    dt = torch.full((2, 30), 0.005)
    seen = []
    net.gru.register_forward_hook(lambda m, inp, out: seen.append(inp[0]))
    _, (h, g) = net(acc, gyr, dt)
    ref, last = derotated_averages(acc[0].double().numpy(), gyr[0].double().numpy(), 0.005, order=2)
    np.testing.assert_allclose(seen[0][0, :, 7:].numpy(), ref.reshape(30, -1) / 9.81, rtol=1e-6, atol=1e-6)
    assert g.shape == (2, len(AVERAGE_TAUS), 12)
    np.testing.assert_allclose(g[0].numpy(), last, rtol=0, atol=1e-6)
    first, _ = derotated_averages(acc[0].double().numpy(), gyr[0].double().numpy(), 0.005)
    assert np.abs(first - ref).max() > 1e-3
    with torch.no_grad():
        state = [x[0].double().numpy().copy() for x in net.initial_state(acc[:1, 0])]
    assert state[1].shape == (len(AVERAGE_TAUS), 12)
    a0, g0, d0 = (x[0].double().numpy() for x in (acc, gyr, dt))
    gru_advance(net, a0, g0, d0, state)
    _, (_, g_net) = net(acc[:1], gyr[:1], dt[:1], net.initial_state(acc[:1, 0]))
    np.testing.assert_allclose(state[1], g_net[0].numpy(), rtol=0, atol=1e-9)
    for bad in (3, True, "2"):
        with pytest.raises(ValueError, match="avg_order must be 1 or 2"):
            build_network("gru", **tiny["gru"], derotate=1, avg_order=bad)
    with pytest.raises(ValueError, match="needs derotate=1"):
        build_network("gru", **tiny["gru"], avg_order=2)


def test_blend_head_is_a_weighted_average_of_the_averages(tiny):
    """blend=1: untrained (zero correction) the output's up direction is the softmax-weighted
    average of the derotated averages; with the weight logits forced, that of one time constant."""
    from imubench.estimators.learned.averages import derotated_averages
    torch.manual_seed(4)
    net = build_network("gru", **tiny["gru"], derotate=1, blend=1).eval()
    assert net.config()["blend"] is True and net.out.out_features == 6 + 3
    acc, gyr, _ = _window_batch(b=2, n=20)
    dt = torch.full((2, 20), 0.005)
    g, _ = derotated_averages(acc[1].double().numpy(), gyr[1].double().numpy(), 0.005)
    with torch.no_grad():
        net.out.weight.zero_()
        net.out.bias.zero_()
        net.out.bias[net.taus.index(2.0)] = 50.0                    # all weight on the 2 s average
    q, _ = net(acc, gyr, dt)
    up = Q.rotate(Q.conj(q[1].detach().double().numpy()), np.array([0.0, 0.0, 1.0]))
    g2 = g[:, net.taus.index(2.0)]
    np.testing.assert_allclose(up, g2 / np.linalg.norm(g2, axis=1, keepdims=True), atol=2e-6)
    np.testing.assert_allclose(Q.heading(q.detach().double().numpy()), 0.0, atol=1e-5)


def test_skip_head_expresses_an_average_exactly(tiny):
    """skip=1: with the GRU's part of the output layer zeroed and the layer mapping the 4 s average
    g to (1 + g_z, g_y, -g_x, 0) (g divided by 9.81), the output's gravity direction is that average's."""
    from imubench.estimators.learned.averages import derotated_averages
    net = build_network("gru", **tiny["gru"], derotate=1, skip=1).eval()
    assert net.out.in_features == tiny["gru"]["hidden"] + 18 and net.config()["skip"] is True
    j = tiny["gru"]["hidden"] + 3 * net.taus.index(4.0)          # the 4 s average's columns
    with torch.no_grad():
        net.out.weight.zero_()
        net.out.bias.copy_(torch.tensor([1.0, 0, 0, 0]))
        net.out.weight[0, j + 2], net.out.weight[1, j + 1], net.out.weight[2, j] = 1.0, 1.0, -1.0
    acc, gyr, _ = _window_batch(b=2, n=20)
    q, _ = net(acc, gyr, torch.full((2, 20), 0.005))
    g, _ = derotated_averages(acc[0].double().numpy(), gyr[0].double().numpy(), 0.005)
    g4 = g[:, net.taus.index(4.0)]
    up = Q.rotate(Q.conj(q[0].detach().double().numpy()), np.array([0.0, 0.0, 1.0]))   # gravity direction, sensor frame
    cos = np.sum(up * g4, axis=1) / np.linalg.norm(g4, axis=1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.5


def test_unknown_architecture():
    with pytest.raises(ValueError, match="modela"):
        build_network("modeld")


@pytest.mark.parametrize("lp_order", [1, 2])
def test_gatedcf_numba_kernel_equals_torch(tiny, moving_trial, lp_order):
    from imubench.core.metrics import evaluate
    from imubench.estimators.learned.models import GatedCFEstimator
    torch.manual_seed(2)
    net = build_network("grucf", **tiny["grucf"], lp_order=lp_order)
    with torch.no_grad():
        net.head.weight.normal_(0, 0.5)   # make the gate and bias actually vary
    d = torch.tensor(moving_trial.sensors().dt)[None]
    with torch.no_grad():
        ref, _ = net.double()(torch.tensor(moving_trial.acc)[None], torch.tensor(moving_trial.gyr)[None], d)
    q = GatedCFEstimator.from_network(net).estimate(moving_trial)
    np.testing.assert_allclose(np.abs(np.sum(q * ref[0].numpy(), axis=1)), 1.0, atol=1e-9)
    assert evaluate(moving_trial, q)["inclination"] < 20.0  # a complementary filter, even untrained


@pytest.mark.parametrize("lp_order", [1, 2])
def test_gatedcf_streaming_equals_full(tiny, lp_order):
    torch.manual_seed(3)
    net = build_network("grucf", **tiny["grucf"], lp_order=lp_order).double()
    acc, gyr, _ = _window_batch(b=2, n=20)
    acc, gyr = acc.double(), gyr.double()
    dt = torch.full((2, 20), 0.01, dtype=torch.float64)
    with torch.no_grad():
        full, _ = net(acc, gyr, dt)
        a, st = net(acc[:, :7], gyr[:, :7], dt[:, :7])
        b, _ = net(acc[:, 7:], gyr[:, 7:], dt[:, 7:], st)
    torch.testing.assert_close(torch.cat([a, b], dim=1), full, rtol=0, atol=1e-12)


def test_gatedcf_second_order_low_pass_is_scipys_butterworth():
    """lp_order=2: with the correction closed (max_rate ~ 0) and no rotation, the filter state holds
    scipy's second-order Butterworth output (cut-off sqrt(2)/(2 pi tau_acc)) of the earth-frame
    accelerometer, from its steady state; torch and the numba kernel alike. Its coefficients are
    scipy.signal.butter's at any dt."""
    from scipy.signal import butter, lfilter, lfilter_zi

    from imubench.estimators.learned.models import gatedcf_advance
    from imubench.estimators.learned.networks import _butter2

    for dt, tau in ((0.01, 3.0), (1 / 286.0, 0.7), (0.05, 10.0)):
        b, a = butter(2, np.sqrt(2) / (2 * np.pi * tau), fs=1 / dt)
        b0, a1, a2 = (float(x) for x in _butter2(torch.tensor(dt, dtype=torch.float64), tau))
        np.testing.assert_allclose([b0, 2 * b0, b0, a1, a2], [b[0], b[1], b[2], a[1], a[2]], rtol=1e-12)
    rng = np.random.default_rng(4)
    n, dt, tau = 400, 0.01, 0.5
    acc = np.array([0.0, 0.0, 9.81]) + rng.normal(scale=2.0, size=(n, 3))
    acc[0] = [0.0, 0.0, 9.81]
    gyr = np.zeros((n, 3))
    net = build_network("grucf", hidden=4, lp_order=2, tau_acc=tau, max_rate=1e-12, max_ki=1e-12).double()
    with torch.no_grad():
        net.head.bias[1] = -50.0  # no rest update of the bias
        _, st = net(torch.tensor(acc)[None], torch.tensor(gyr)[None], torch.full((1, n), dt, dtype=torch.float64))
    b, a = butter(2, np.sqrt(2) / (2 * np.pi * tau), fs=1 / dt)
    y = lfilter(b, a, acc, axis=0, zi=lfilter_zi(b, a)[:, None] * acc[0][None])[0]
    np.testing.assert_allclose(st[1][0, 0:3].numpy(), y[-1], atol=1e-9)
    np.testing.assert_allclose(st[1][0, 3:6].numpy(), y[-2], atol=1e-9)
    np.testing.assert_allclose(st[1][0, 6:9].numpy(), acc[-1], atol=1e-9)
    with torch.no_grad():
        state = [x[0].double().numpy().copy() for x in net.initial_state(torch.tensor(acc[:1]))]
    assert state[1].shape == (12,)
    gatedcf_advance(net, acc, gyr, np.full(n, dt), state)
    np.testing.assert_allclose(state[1][0:3], y[-1], atol=1e-9)
    assert np.abs(y[-1] - acc[-1]).max() > 0.1  # it did filter


def test_gatedcf_lp_order_is_checked_and_kept_in_the_config():
    assert build_network("grucf", hidden=4).config()["lp_order"] == 1
    assert build_network("grucf", hidden=4, lp_order=2).config()["lp_order"] == 2
    for bad in (3, 0, True, "2"):
        with pytest.raises(ValueError, match="lp_order must be 1 or 2"):
            build_network("grucf", hidden=4, lp_order=bad)


def test_gatedcf_rest_bias_estimation_finds_gyro_bias():
    """Untrained grucf at rest: the rest detector fires and the bias state converges to the gyro bias."""
    from imubench.datasets.synthetic import SPECS, generate_trial
    from imubench.estimators.learned.models import gatedcf_advance
    spec = next(s for s in SPECS if s.name == "static_tilted_100hz")
    trial = generate_trial(spec, 0, noise_free=True)
    true_bias = np.array([0.01, -0.02, 0.005])          # rad/s, within the rest threshold
    gyr = trial.gyr + true_bias
    torch.manual_seed(0)
    net = build_network("grucf", hidden=8)
    with torch.no_grad():
        state = [x[0].double().numpy().copy() for x in net.initial_state(torch.tensor(trial.acc[:1]))]
    gatedcf_advance(net, trial.acc, gyr, trial.sensors().dt, state)
    bias, t_rest = state[3], state[6]
    assert t_rest[0] > 25.0                              # at rest after the first 1.5 s
    np.testing.assert_allclose(bias, true_bias, atol=2e-4)
    with torch.no_grad():                                # rest gain closed: the bias stays at zero
        net.head.bias[1] = -30.0
    state = [x[0].double().numpy().copy() for x in net.initial_state(torch.tensor(trial.acc[:1]))]
    gatedcf_advance(net, trial.acc, gyr, trial.sensors().dt, state)
    assert np.abs(state[3]).max() < 1e-3


def test_model_a_inference_path_matches_its_training_path(tiny):
    """Without gradient Model A runs its per-axis branch axis by axis and Mish in three passes: the
    same network to float32 rounding; with gradient (training) the grouped convolution and torch's Mish."""
    from imubench.estimators.learned.checkpoint import load_checkpoint
    from imubench.estimators.learned.models import shipped_weights
    from imubench.estimators.learned.networks import Mish

    x = torch.linspace(-30, 30, 200_001)
    with torch.no_grad():
        fast = Mish()(x)
    assert torch.max(torch.abs(fast - torch.nn.functional.mish(x))) <= 1e-6
    assert torch.equal(Mish()(x), torch.nn.functional.mish(x))                # with gradient: torch's op
    torch.manual_seed(0)
    nets = [build_network("modela", **dict(tiny["modela"], filters=5)).eval(),
            load_checkpoint(shipped_weights("modela"))[0]]
    for net in nets:
        acc, gyr, _ = _window_batch(6, net.window)
        fs = torch.tensor([50.0, 100.0, 200.0, 285.714, 100.0, 50.0])
        train_path = net(acc, gyr, fs)
        assert train_path.requires_grad
        with torch.no_grad():
            inference = net(acc, gyr, fs)
            axis = net._axis_branch(torch.cat([acc, gyr], -1).transpose(1, 2))
        grouped = net.pool_layer(torch.nn.functional.mish(net.axis_conv(torch.cat([acc, gyr], -1).transpose(1, 2))))
        assert axis.shape == grouped.shape and torch.max(torch.abs(axis - grouped)) <= 1e-6
        assert torch.max(torch.abs(inference - train_path.detach())) <= 1e-6


@pytest.mark.parametrize("c_in,stride,dilation,groups", [(3, 1, 1, 1), (32, 1, 1, 1), (6, 2, 1, 2), (4, 1, 2, 1)])
def test_channels_last_conv_equals_conv1d(c_in, stride, dilation, groups):
    """ChannelsLastConv1d: with gradient torch's Conv1d itself (bit for bit); without gradient the
    same convolution to float32 rounding, whatever the stride, dilation and groups."""
    from imubench.estimators.learned.networks import ChannelsLastConv1d

    torch.manual_seed(c_in)
    conv = ChannelsLastConv1d(c_in, 8, 5, stride=stride, padding=2, dilation=dilation, groups=groups)
    plain = torch.nn.Conv1d(c_in, 8, 5, stride=stride, padding=2, dilation=dilation, groups=groups)
    plain.load_state_dict(conv.state_dict())
    x = torch.randn(7, c_in, 41).transpose(1, 2).contiguous().transpose(1, 2)  # non-contiguous, as in Model C
    assert torch.equal(conv(x), plain(x))
    with torch.no_grad():
        fast, want = conv(x), plain(x)
    assert fast.shape == want.shape and torch.max(torch.abs(fast - want)) <= 1e-5 * torch.max(torch.abs(want))


def test_model_c_inference_path_matches_its_training_path(tiny):
    """Without gradient Model C runs its convolutions channels-last: the same network to float32
    rounding; with gradient (training) torch's Conv1d."""
    from imubench.estimators.learned.checkpoint import load_checkpoint
    from imubench.estimators.learned.models import shipped_weights

    torch.manual_seed(0)
    nets = [build_network("modelc", **dict(tiny["modelc"])).eval(), load_checkpoint(shipped_weights("modelc"))[0]]
    for net in nets:
        acc, gyr, _ = _window_batch(6, net.window)
        fs = torch.tensor([50.0, 100.0, 200.0, 285.714, 100.0, 50.0])
        train_path = net(acc, gyr, fs)
        with torch.no_grad():
            inference = net(acc, gyr, fs)
        assert torch.max(torch.abs(inference - train_path.detach())) <= 1e-6
