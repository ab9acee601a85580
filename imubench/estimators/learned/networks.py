"""The networks: Models A, B, C (Golroudbari & Sabour 2023, as in the authors' public Keras code)
and a RIANN-style GRU (Weber et al. 2021), in PyTorch.

Window networks take a window of ``N`` samples, ``acc`` (B, N, 3) m/s² specific force and ``gyr``
(B, N, 3) rad/s, both in the sensor frame, plus the sampling rate ``fs`` (B,) Hz, and return one
unit quaternion (B, 4) ``w, x, y, z``, sensor -> earth with ZYX yaw = 0 (the attitude of the
window's target sample). The GRU takes a whole sequence (B, T, ...) plus its hidden state and
returns one quaternion per sample (causal, stateful). A window network built with ``derotate``
is given the accelerometer window in the target sample's sensor frame instead
(:func:`~.windows.network_signals`; the estimator and the trainer prepare it, the layers are the same).

Inputs are scaled inside the network (recorded in every checkpoint as ``normalisation``):
``acc / 9.81`` (:data:`~imubench.core.constants.NOMINAL_GRAVITY`), ``gyr`` in rad/s unchanged,
``fs / 100`` (Hz/100), ``dt · 100`` (s·100).
Gaussian-noise layers add noise in the raw input units (m/s², rad/s) during training only.
Widths are constructor arguments, so tests and CPU budgets can shrink them without changing the
architecture; the defaults are the authors' code values.
"""
from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from ...core.constants import NOMINAL_GRAVITY
from . import tquat
from .averages import AVERAGE_TAUS, derotated_averages
from .declarations import learned_model

__all__ = ["ModelA", "ModelB", "ModelC", "RiannGRU", "GatedCF", "WindowNet", "build_network", "GaussianNoise", "Mish",
           "NORMALISATION"]

#: Input scaling applied inside every network (part of each checkpoint's metadata).
NORMALISATION: dict[str, float] = {"acc_scale": 1.0 / NOMINAL_GRAVITY, "gyr_scale": 1.0, "fs_scale": 1.0 / 100.0,
                                   "dt_scale": 100.0}


class GaussianNoise(nn.Module):
    """Adds N(0, σ²) noise while training (Keras ``GaussianNoise``); identity in eval mode."""

    def __init__(self, std: float):
        super().__init__()
        self.std = float(std)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.training and self.std > 0:
            return x + torch.randn_like(x) * self.std
        return x


class TimeDense(nn.Module):
    """Keras ``Dense`` on a (B, T, C) sequence: the same linear layer + activation at every step."""

    def __init__(self, c_in: int, c_out: int, act: nn.Module):
        super().__init__()
        self.lin = nn.Linear(c_in, c_out)
        self.act = act

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.lin(x))


class Mish(nn.Mish):
    """Mish, ``x·tanh(ln(1 + eˣ))``. Without gradient (inference) in three in-place passes (exp,
    log1p, tanh) and a product: on a CPU about twice as fast as torch's fused kernel, equal to it
    within float32 rounding (≤ 1 ulp). With gradient torch's own op, so training is unchanged."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.is_grad_enabled():
            return super().forward(x)
        y = torch.exp(x)
        y.log1p_()
        y.tanh_()
        return y.mul_(x)


class ChannelsLastConv1d(nn.Conv1d):
    """Conv1d that without gradient (inference) runs as a 2-D convolution over (B, C, 1, N) in
    channels-last memory: oneDNN's kernels for that layout are 2-7x faster on a CPU for these
    small channel counts, and equal to the channels-first ones within float32 rounding (the
    sums run in another order). With gradient torch's own Conv1d, so training is unchanged."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.is_grad_enabled() or self.padding_mode != "zeros" or x.ndim != 3:
            return super().forward(x)
        w = self.weight.unsqueeze(2).contiguous(memory_format=torch.channels_last)
        x = x.unsqueeze(2).contiguous(memory_format=torch.channels_last)
        return nn.functional.conv2d(x, w, self.bias, (1, self.stride[0]), (0, self.padding[0]),
                                    (1, self.dilation[0]), self.groups).squeeze(2)


def _same_conv(c_in: int, c_out: int, k: int, groups: int = 1, channels_last: bool = False) -> nn.Conv1d:
    """Conv1d with Keras ``padding="same"`` for odd kernels (:class:`ChannelsLastConv1d` at inference
    with ``channels_last``)."""
    if k % 2 != 1:
        raise ValueError(f"kernel size must be odd for 'same' padding, got {k}")
    return (ChannelsLastConv1d if channels_last else nn.Conv1d)(c_in, c_out, k, padding=k // 2, groups=groups)


class WindowNet(nn.Module):
    """Base of Models A, B, C: input scaling and noise, the yaw-free unit-quaternion head."""

    arch: ClassVar[str] = ""

    def __init__(self, window: int, noise_std: float, input_rate: float = 0.0, derotate: bool = False):
        super().__init__()
        if window < 3:
            raise ValueError(f"window must be at least 3 samples, got {window}")
        if input_rate < 0:
            raise ValueError(f"input_rate must be 0 (native rate) or a rate in Hz, got {input_rate}")
        self.window = int(window)
        self.noise_std = float(noise_std)
        #: Hz; 0: the trial's own rate (the paper); else trials are resampled to it in training and inference
        self.input_rate = float(input_rate)
        #: the accelerometer windows are given in the target sample's frame (gyroscope-derotated at the
        #: trial's own rate, :func:`~.windows.network_signals`); False: as recorded (the paper)
        if derotate not in (True, False):   # 0/1 (--net derotate=1) or a bool; not a string such as "false"
            raise ValueError(f"derotate must be 0 or 1, got {derotate!r}")
        self.derotate = bool(derotate)
        self.noise_acc = GaussianNoise(noise_std)
        self.noise_gyr = GaussianNoise(noise_std)

    def config(self) -> dict[str, Any]:
        """Constructor arguments (JSON-friendly): rebuild with ``type(net)(**net.config())``."""
        raise NotImplementedError

    def _inputs(self, acc: torch.Tensor, gyr: torch.Tensor, fs: torch.Tensor):
        if acc.shape[1:] != (self.window, 3) or gyr.shape != acc.shape:
            raise ValueError(f"{self.arch}: expected acc and gyr of shape (B, {self.window}, 3), "
                             f"got {tuple(acc.shape)} and {tuple(gyr.shape)}")
        a = self.noise_acc(acc) * NORMALISATION["acc_scale"]
        g = self.noise_gyr(gyr) * NORMALISATION["gyr_scale"]
        f = (fs.reshape(-1, 1) * NORMALISATION["fs_scale"]).to(a.dtype)
        return a, g, f

    @staticmethod
    def _head(q: torch.Tensor, normalise_first: bool = True) -> torch.Tensor:
        """Dense(4) output -> unit quaternion with ZYX yaw = 0."""
        if normalise_first:
            return tquat.normalize(tquat.remove_heading(tquat.normalize(q)))
        return tquat.normalize(tquat.remove_heading(q))


class ModelA(WindowNet):
    """Model A (CNN + BiLSTM), the authors' ``Model_A``.

    Branch 1: per axis (6) Conv1D(filters, kernel, same, Mish) -> MaxPool(3) [one grouped conv];
    concatenated -> Conv1D(filters, kernel, Mish) -> GaussianNoise -> Dense(dense, Mish) per step
    -> flatten. Branch 2: BiLSTM(lstm) over the 6-channel window -> Dropout -> Dense(dense, Mish)
    per step -> flatten. Branch 3: fs -> Dense(dense, Mish). Concatenate -> Dense(4) -> unit,
    yaw-free quaternion. (The paper's prose says 512-unit dense layers; the code uses 256.)

    Inference (no gradient) runs the per-axis branch axis by axis and Mish in separate passes
    (:meth:`_axis_branch`, :class:`Mish`): the same network to float32 rounding, about 1.5-2x the
    windows per second on a CPU; training runs the grouped convolution and torch's Mish.
    """

    arch = "modela"

    def __init__(self, window: int = 100, filters: int = 128, kernel: int = 11, lstm: int = 128,
                 dense: int = 256, pool: int = 3, dropout: float = 0.2, noise_std: float = 0.25,
                 input_rate: float = 0.0, derotate: bool = False):
        super().__init__(window, noise_std, input_rate, derotate)
        self.filters, self.kernel, self.lstm, self.dense = filters, kernel, lstm, dense
        self.pool, self.dropout_p = pool, dropout
        self.axis_conv = _same_conv(6, 6 * filters, kernel, groups=6)
        self.mish = Mish()
        self.pool_layer = nn.MaxPool1d(pool)
        self.fuse_conv = _same_conv(6 * filters, filters, kernel)
        self.fuse_noise = GaussianNoise(noise_std)
        self.fuse_dense = TimeDense(filters, dense, Mish())
        self.bilstm = nn.LSTM(6, lstm, batch_first=True, bidirectional=True)
        self.lstm_drop = nn.Dropout(dropout)
        self.lstm_dense = TimeDense(2 * lstm, dense, Mish())
        self.fs_dense = nn.Sequential(nn.Linear(1, dense), Mish())
        n_pool = window // pool
        self.out = nn.Linear(n_pool * dense + window * dense + dense, 4)

    def config(self) -> dict[str, Any]:
        return {"window": self.window, "filters": self.filters, "kernel": self.kernel, "lstm": self.lstm,
                "dense": self.dense, "pool": self.pool, "dropout": self.dropout_p, "noise_std": self.noise_std,
                "input_rate": self.input_rate, "derotate": self.derotate}

    def _axis_branch(self, x: torch.Tensor) -> torch.Tensor:
        """Per-axis convolution, Mish and max-pooling: (B, 6, N) -> (B, 6F, N/3). Without gradient
        (inference) it runs axis by axis: six single-channel convolutions with the grouped weights,
        each followed by its Mish and pooling, then one concatenation of the pooled (B, F, N/3)
        parts. The same operations on the same numbers, but the grouped call's (B, 6F, N) output,
        Model A's largest tensor (6x Model C's first layer), is never formed; on a CPU (oneDNN) the
        single-channel convolutions are also 2-3x faster than the grouped one. With gradient it is
        the grouped call, so training (gradients, trained weights) is unchanged."""
        if torch.is_grad_enabled():
            return self.pool_layer(self.mish(self.axis_conv(x)))
        w, b, f = self.axis_conv.weight, self.axis_conv.bias, self.filters
        return torch.cat([self.pool_layer(self.mish(nn.functional.conv1d(
            x[:, i:i + 1], w[i * f:(i + 1) * f], b[i * f:(i + 1) * f], padding=self.kernel // 2))) for i in range(6)],
            dim=1)

    def forward(self, acc: torch.Tensor, gyr: torch.Tensor, fs: torch.Tensor) -> torch.Tensor:
        a, g, f = self._inputs(acc, gyr, fs)
        x = torch.cat([a, g], dim=-1)                            # (B, N, 6)
        c = self._axis_branch(x.transpose(1, 2))                # (B, 6F, N/3)
        c = self.fuse_noise(self.mish(self.fuse_conv(c)))       # (B, F, N/3)
        c = self.fuse_dense(c.transpose(1, 2)).flatten(1)       # (B, N/3·D)
        h, _ = self.bilstm(x)                                   # (B, N, 2H)
        h = self.lstm_dense(self.lstm_drop(h)).flatten(1)       # (B, N·D)
        q = self.out(torch.cat([c, self.fs_dense(f), h], dim=-1))
        return self._head(q)


class ModelB(WindowNet):
    """Model B (per-axis BiLSTMs), the authors' ``Model_B``.

    For each of the 6 axes a BiLSTM(lstm, full sequence) -> Dropout; all concatenated and
    flattened -> Dense(dense, ReLU). fs -> Dense(dense, ReLU). Concatenate -> Dense(dense, ReLU)
    -> GaussianNoise -> Dense(4) -> yaw-free -> unit quaternion.
    """

    arch = "modelb"

    def __init__(self, window: int = 100, lstm: int = 50, dense: int = 256, dropout: float = 0.2,
                 noise_std: float = 0.25, input_rate: float = 0.0, derotate: bool = False):
        super().__init__(window, noise_std, input_rate, derotate)
        self.lstm, self.dense, self.dropout_p = lstm, dense, dropout
        self.axis_lstms = nn.ModuleList(nn.LSTM(1, lstm, batch_first=True, bidirectional=True) for _ in range(6))
        self.drop = nn.Dropout(dropout)
        self.conc_dense = nn.Sequential(nn.Linear(6 * window * 2 * lstm, dense), nn.ReLU())
        self.fs_dense = nn.Sequential(nn.Linear(1, dense), nn.ReLU())
        self.conc2_dense = nn.Sequential(nn.Linear(2 * dense, dense), nn.ReLU())
        self.conc2_noise = GaussianNoise(noise_std)
        self.out = nn.Linear(dense, 4)

    def config(self) -> dict[str, Any]:
        return {"window": self.window, "lstm": self.lstm, "dense": self.dense, "dropout": self.dropout_p,
                "noise_std": self.noise_std, "input_rate": self.input_rate, "derotate": self.derotate}

    def forward(self, acc: torch.Tensor, gyr: torch.Tensor, fs: torch.Tensor) -> torch.Tensor:
        a, g, f = self._inputs(acc, gyr, fs)
        x = torch.cat([a, g], dim=-1)
        feats = [self.drop(lstm(x[..., i:i + 1])[0]).flatten(1) for i, lstm in enumerate(self.axis_lstms)]
        c = self.conc_dense(torch.cat(feats, dim=-1))
        c = self.conc2_noise(self.conc2_dense(torch.cat([c, self.fs_dense(f)], dim=-1)))
        # the authors' order: AttLayer (normalise, yaw = 0) and then l2-normalise
        return self._head(self.out(c))


class ModelC(WindowNet):
    """Model C (CNN + BiLSTM), the authors' ``Model_C``.

    acc and gyr each: Conv1D(filters, kernel, Mish) ×2 -> MaxPool(3); concatenated ->
    Conv1D(filters, kernel, Mish) -> flatten. BiLSTM(lstm) over the 6-channel window -> Mish ->
    flatten. fs -> Dense(dense, Mish). Concatenate -> Dense(dense, Mish) -> Dense(4) -> unit,
    yaw-free quaternion. The code's first BiLSTM ("LSTM1" + noise) feeds nothing and is omitted;
    the code has no dropout in Model C. Inference (no gradient) runs the convolutions channels-last
    (:class:`ChannelsLastConv1d`); training runs torch's Conv1d.
    """

    arch = "modelc"

    def __init__(self, window: int = 100, filters: int = 128, kernel: int = 11, lstm: int = 128,
                 dense: int = 256, pool: int = 3, noise_std: float = 0.25, input_rate: float = 0.0,
                 derotate: bool = False):
        super().__init__(window, noise_std, input_rate, derotate)
        self.filters, self.kernel, self.lstm, self.dense, self.pool = filters, kernel, lstm, dense, pool
        mish = nn.Mish

        def branch():
            return nn.Sequential(_same_conv(3, filters, kernel, channels_last=True), mish(),
                                 _same_conv(filters, filters, kernel, channels_last=True), mish(), nn.MaxPool1d(pool))

        self.acc_cnn = branch()
        self.gyr_cnn = branch()
        self.fuse = nn.Sequential(_same_conv(2 * filters, filters, kernel, channels_last=True), mish())
        self.bilstm = nn.LSTM(6, lstm, batch_first=True, bidirectional=True)
        self.lstm_act = mish()
        self.fs_dense = nn.Sequential(nn.Linear(1, dense), mish())
        n_pool = window // pool
        self.hidden = nn.Sequential(nn.Linear(n_pool * filters + dense + window * 2 * lstm, dense), mish())
        self.out = nn.Linear(dense, 4)

    def config(self) -> dict[str, Any]:
        return {"window": self.window, "filters": self.filters, "kernel": self.kernel, "lstm": self.lstm,
                "dense": self.dense, "pool": self.pool, "noise_std": self.noise_std, "input_rate": self.input_rate,
                "derotate": self.derotate}

    def forward(self, acc: torch.Tensor, gyr: torch.Tensor, fs: torch.Tensor) -> torch.Tensor:
        a, g, f = self._inputs(acc, gyr, fs)
        ca = self.acc_cnn(a.transpose(1, 2))
        cg = self.gyr_cnn(g.transpose(1, 2))
        c = self.fuse(torch.cat([ca, cg], dim=1)).flatten(1)    # (B, F·N/3), channel-major
        h, _ = self.bilstm(torch.cat([a, g], dim=-1))
        h = self.lstm_act(h).flatten(1)
        x = self.hidden(torch.cat([c, self.fs_dense(f), h], dim=-1))
        return self._head(self.out(x))


class RiannGRU(nn.Module):
    """RIANN-style recurrent estimator: per step ``[acc/9.81, gyr, dt·100]`` (7) -> GRU(hidden,
    layers) -> Dense(4) -> unit quaternion with ZYX yaw = 0. Causal and stateful: feeding a trial
    in chunks with the returned state equals feeding it at once. (RIANN itself: 2 × GRU(200).)

    With ``derotate`` each step also gets the causal exponential averages of the
    gyroscope-derotated accelerometer for the time constants ``taus`` (s), divided by 9.81
    (:func:`~.averages.derotated_averages`, float64, no gradient: they depend on the inputs only),
    and the state is the pair ``(h (B, layers, hidden), averages (B, K, 3) m/s², float64)``, batch first
    (:meth:`initial_state`); without it the state is the GRU's ``(layers, B, hidden)``. With ``skip``
    (needs ``derotate``) the output layer sees the averages beside the GRU's output: a linear map of
    a gravity vector ``g`` (sensor frame), ``(|g| + g_z, g_y, -g_x, 0)``, is a quaternion whose
    inclination is ``g``'s, so the layer alone can already express any fixed blend of the averages.
    With ``blend`` (needs ``derotate``) the output layer gives, per step, softmax weights of the K
    averages and a correction vector (zero at initialisation): the estimate is the yaw-free attitude
    whose up direction is the weighted average plus the correction (:func:`~.tquat.from_gravity`):
    a complementary filter whose time constant the GRU picks per sample. With ``avg_order=2``
    (needs ``derotate``) each average is a second-order Butterworth low-pass of the derotated
    accelerometer instead (VQF's filter, ``derotated_averages(order=2)``); the state's averages are
    then (B, K, 12), each filter's last two outputs and inputs."""

    arch = "gru"

    def __init__(self, hidden: int = 200, layers: int = 2, noise_std: float = 0.0, dropout: float = 0.0,
                 derotate: bool = False, taus: tuple[float, ...] | list[float] | None = None, skip: bool = False,
                 blend: bool = False, avg_order: int = 1):
        super().__init__()
        if isinstance(avg_order, bool) or avg_order not in (1, 2):
            raise ValueError(f"gru: avg_order must be 1 or 2, got {avg_order!r}")
        if avg_order == 2 and not derotate:
            raise ValueError("gru: avg_order=2 (Butterworth low-passes instead of the derotated averages) needs "
                             "derotate=1")
        self.avg_order = int(avg_order)
        for name, flag in (("derotate", derotate), ("skip", skip), ("blend", blend)):
            if not isinstance(flag, (bool, int)):
                raise ValueError(f"gru: {name} must be 0 or 1, got {flag!r}")
        if (skip or blend) and not derotate:
            raise ValueError(f"gru: {'skip' if skip else 'blend'}=1 (an output from the derotated averages) needs "
                             "derotate=1")
        if skip and blend:
            raise ValueError("gru: skip=1 and blend=1 are two different output layers; choose one")
        self.hidden, self.layers, self.noise_std, self.dropout_p = hidden, layers, float(noise_std), dropout
        self.derotate, self.skip, self.blend = bool(derotate), bool(skip), bool(blend)
        self.taus = tuple(float(t) for t in (AVERAGE_TAUS if taus is None else taus)) if self.derotate else ()
        self.noise_acc = GaussianNoise(noise_std)
        self.noise_gyr = GaussianNoise(noise_std)
        self.gru = nn.GRU(7 + 3 * len(self.taus), hidden, num_layers=layers, batch_first=True,
                          dropout=dropout if layers > 1 else 0.0)
        if self.blend:      # K weights of the averages, then a 3-vector correction that starts at zero
            self.out = nn.Linear(hidden, len(self.taus) + 3)
            with torch.no_grad():
                self.out.weight[len(self.taus):].zero_()
                self.out.bias[len(self.taus):].zero_()
        else:
            self.out = nn.Linear(hidden + (3 * len(self.taus) if self.skip else 0), 4)

    def config(self) -> dict[str, Any]:
        cfg = {"hidden": self.hidden, "layers": self.layers, "noise_std": self.noise_std, "dropout": self.dropout_p}
        if self.derotate:
            cfg.update(derotate=True, taus=list(self.taus))
        if self.skip:
            cfg.update(skip=True)
        if self.blend:
            cfg.update(blend=True)
        if self.avg_order != 1:
            cfg.update(avg_order=self.avg_order)
        return cfg

    def initial_state(self, acc0: torch.Tensor, q0: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """The derotated GRU's state before samples ``acc0`` (B, 3): zero hidden state, every average
        at ``acc0``. Feeding that sample from it turns the averages by its gyroscope step (nothing
        at rest), where ``state=None`` starts them at it exactly. (``q0``: unused, no attitude state.)"""
        if not self.derotate:
            raise ValueError("gru: a start state (--burn-in) needs --net derotate=1; the plain GRU starts at zero")
        h = torch.zeros(acc0.shape[0], self.layers, self.hidden, dtype=acc0.dtype, device=acc0.device)
        return h, acc0[:, None, :].double().repeat(1, len(self.taus), 1 if self.avg_order == 1 else 4)

    def _averages(self, acc: torch.Tensor, gyr: torch.Tensor, dt: torch.Tensor,
                  g0: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """Derotated averages (B, T, 3K) in ``acc``'s dtype and their last values (B, K, 3, float64),
        from ``g0`` (B, K, 3) or, None, from the first samples."""
        a, w, d = (x.detach().double().cpu().numpy() for x in (acc, gyr, dt))
        g = [None] * len(a) if g0 is None else g0.detach().double().cpu().numpy()
        feats, last = zip(*(derotated_averages(a[b], w[b], d[b], self.taus, g[b], order=self.avg_order)
                            for b in range(len(a))), strict=True)
        f = torch.from_numpy(np.stack(feats).reshape(len(a), a.shape[1], -1)).to(acc.dtype).to(acc.device)
        return f, torch.from_numpy(np.stack(last)).to(acc.device)

    def forward(self, acc: torch.Tensor, gyr: torch.Tensor, dt: torch.Tensor,
                state: torch.Tensor | tuple[torch.Tensor, ...] | None = None):
        """``acc``, ``gyr`` (B, T, 3), ``dt`` (B, T) s -> (quaternions (B, T, 4), state)."""
        if acc.ndim != 3 or acc.shape[-1] != 3 or gyr.shape != acc.shape or dt.shape != acc.shape[:2]:
            raise ValueError(f"gru: expected acc, gyr (B, T, 3) and dt (B, T), got {tuple(acc.shape)}, "
                             f"{tuple(gyr.shape)}, {tuple(dt.shape)}")
        acc, gyr = self.noise_acc(acc), self.noise_gyr(gyr)
        parts = [acc * NORMALISATION["acc_scale"], gyr * NORMALISATION["gyr_scale"],
                 (dt * NORMALISATION["dt_scale"]).unsqueeze(-1).to(acc.dtype)]
        if self.derotate:
            if state is None:
                h0, g0 = torch.zeros(acc.shape[0], self.layers, self.hidden, dtype=acc.dtype, device=acc.device), None
            else:
                h0, g0 = state
            feats, g_last = self._averages(acc, gyr, dt, g0)
            feats = feats * NORMALISATION["acc_scale"]
            h, h_last = self.gru(torch.cat(parts + [feats], dim=-1), h0.transpose(0, 1).contiguous().to(acc.dtype))
            state = (h_last.transpose(0, 1), g_last)
            if self.blend:
                o = self.out(h)
                k = len(self.taus)
                w = torch.softmax(o[..., :k], dim=-1).unsqueeze(-1)
                up = (w * feats.reshape(*feats.shape[:-1], k, 3)).sum(-2) + o[..., k:]
                return tquat.normalize(tquat.from_gravity(up)), state
            if self.skip:
                h = torch.cat([h, feats], dim=-1)
        else:
            h, state = self.gru(torch.cat(parts, dim=-1), state)
        q = tquat.normalize(tquat.remove_heading(tquat.normalize(self.out(h))))
        return q, state


def _exp_rotvec(rv: torch.Tensor) -> torch.Tensor:
    """Quaternion ``exp(rv/2)`` of rotation vectors (..., 3) rad, smooth through zero."""
    angle2 = (rv * rv).sum(-1, keepdim=True)
    angle = torch.sqrt(angle2 + 1e-30)
    k = torch.where(angle < 1e-4, 0.5 - angle2 / 48.0, torch.sin(0.5 * angle) / angle.clamp_min(1e-4))
    return torch.cat([torch.cos(0.5 * angle), k * rv], dim=-1)


def _rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``q ⊗ (0, v) ⊗ q*`` for unit ``q`` (..., 4) and vectors (..., 3)."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * torch.linalg.cross(u, v)
    return v + w * t + torch.linalg.cross(u, t)


def _butter2(d: torch.Tensor, tau: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(b0, a1, a2)`` of the second-order Butterworth low-pass with cut-off ``√2/(2π·tau)`` Hz
    for sample period ``d`` (s), bilinear transform with prewarping (``scipy.signal.butter(2, fc,
    fs=1/d)``; ``b1 = 2·b0``, ``b2 = b0``, ``a0 = 1``)."""
    k = torch.tan(d / (math.sqrt(2.0) * tau))  # tan(π·fc·d)
    k2 = k * k
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k2)
    return k2 * norm, 2.0 * (k2 - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k2) * norm


class GatedCF(nn.Module):
    """GRU-gated complementary filter with rest and motion gyroscope-bias estimation (imubench's own
    design, not from the paper).

    Strapdown gyroscope integration, corrected towards gravity as seen in a low-passed, earth-frame
    accelerometer signal (as VQF does); a gyroscope bias state is pulled towards the low-passed
    gyroscope while a rest detector fires and, during motion, integrates the inclination error
    (as Mahony's integral term). A GRU cell picks the correction rate and both bias gains at every
    sample. Per sample (``q`` sensor -> earth, ``dt`` s):

    1. ``q ← q ⊗ exp((gyr - b)·dt/2)``; ``a_e = q ⊗ acc ⊗ q*`` (m/s², earth frame);
    2. ``a_lp ← a_lp + β(a_e - a_lp)``, ``β = 1 - exp(-dt/tau_acc)`` (``lp_order=1``), or with
       ``lp_order=2`` the second-order Butterworth low-pass that VQF uses for the same signal
       (cut-off ``√2/(2π·tau_acc)`` Hz, bilinear transform with prewarping at each sample's ``dt``,
       direct form I: its past inputs and outputs are the state); ``u = a_lp/|a_lp|``;
       ``e`` = rotation vector (rad, horizontal, earth frame) that turns ``u`` onto up;
    3. rest detector (VQF's rule and thresholds): ``g_lp``, ``s_lp`` = gyr, acc low-passed with
       ``tau_rest``; at rest when ``|gyr - g_lp| < rest_gyr`` and ``|acc - s_lp| < rest_acc`` have
       held for ``rest_time`` s;
    4. GRU cell on ``[acc/9.81, gyr, dt·100, u, |acc|/9.81 - 1, |a_e - a_lp|/9.81, |gyr - g_lp|,
       |acc - s_lp|/9.81, rest]`` -> correction rate ``r = max_rate·σ(o₀)`` (1/s), rest gain
       ``k_r = σ(o₁)``, integral gain ``k_i = max_ki·σ(o₂)`` (1/s²);
    5. ``b ← clip(b + rest·k_r·(dt/T)·(g_lp - b) - k_i·dt·(q* ⊗ e ⊗ q), ±max_bias)``, where ``T``
       (s) is the rest time seen so far, capped at ``rest_memory`` and forgotten in motion with
       time constant ``bias_forget`` (so the first rest averages quickly, like a Kalman update with
       a large initial variance, and later rests average over ``rest_memory``);
    6. rotate ``q`` (and ``a_lp``, with ``lp_order=2`` every past input and output) in the earth
       frame by ``(1 - exp(-r·dt))·e``.

    The first sample sets ``q`` from the accelerometer (shortest arc) and ``a_lp = |acc|·up`` (with
    ``lp_order=2`` the filter's whole past, its steady state for that input).
    Untrained (``r ≈ 1.3/s``, ``k_r ≈ 0.95``, ``k_i ≈ 0``) it is a complementary filter with rest
    bias estimation. Inputs and outputs as :class:`RiannGRU` (causal, stateful; state
    ``(q, a_lp, h, b, g_lp, s_lp, t_rest, T)``; ``a_lp`` (B, 3), or (B, 12) = the last two outputs
    and the last two inputs with ``lp_order=2``). Training runs a Python loop over samples; inference
    uses the numba kernel in :mod:`.gatedcf_kernel`, which computes the same recursion.
    """

    arch = "grucf"
    n_inputs: ClassVar[int] = 15

    def __init__(self, hidden: int = 32, tau_acc: float = 3.0, max_rate: float = 5.0, max_bias: float = 0.1,
                 max_ki: float = 0.05, tau_rest: float = 0.5, rest_gyr: float = 0.035, rest_acc: float = 0.5,
                 rest_time: float = 1.5, rest_memory: float = 10.0, bias_forget: float = 100.0,
                 lp_order: int = 1):
        super().__init__()
        if isinstance(lp_order, bool) or lp_order not in (1, 2):
            raise ValueError(f"grucf: lp_order must be 1 or 2, got {lp_order!r}")
        self.lp_order = int(lp_order)
        self.hidden, self.tau_acc = hidden, float(tau_acc)
        self.max_rate, self.max_bias = float(max_rate), float(max_bias)
        self.max_ki, self.tau_rest, self.rest_gyr = float(max_ki), float(tau_rest), float(rest_gyr)
        self.rest_acc, self.rest_time = float(rest_acc), float(rest_time)
        self.rest_memory, self.bias_forget = float(rest_memory), float(bias_forget)
        self.cell = nn.GRUCell(self.n_inputs, hidden)
        self.head = nn.Linear(hidden, 3)
        with torch.no_grad():  # start as a complementary filter with rest bias estimation
            self.head.weight.mul_(0.1)
            self.head.bias.copy_(torch.tensor([-1.0, 3.0, -4.0]))

    def config(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("hidden", "tau_acc", "max_rate", "max_bias", "max_ki", "tau_rest",
                                              "rest_gyr", "rest_acc", "rest_time", "rest_memory", "bias_forget",
                                              "lp_order")}

    def initial_state(self, acc0: torch.Tensor, q0: torch.Tensor | None = None):
        """State before the first sample: attitude from its accelerometer reading ``acc0`` (B, 3)
        m/s² (shortest arc to up), or ``q0`` (B, 4) when given (training from a known attitude);
        no bias, low-passed gyroscope 0, low-passed accelerometer ``acc0``, no rest seen."""
        n0 = acc0.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        a0 = acc0 / n0
        up = torch.zeros_like(a0)
        up[:, 2] = 1.0
        if q0 is None:
            q = tquat.normalize(torch.cat([1.0 + a0[:, 2:3], torch.linalg.cross(a0, up)], dim=-1))
            a_lp = up * n0
        else:
            q = tquat.normalize(q0)
            a_lp = up * NOMINAL_GRAVITY
        if self.lp_order == 2:  # outputs y[k-1], y[k-2], inputs x[k-1], x[k-2]: the steady state
            a_lp = a_lp.repeat(1, 4)
        zeros = acc0.new_zeros(acc0.shape[0], 3)
        return (q, a_lp, acc0.new_zeros(acc0.shape[0], self.hidden), zeros, zeros.clone(), acc0.clone(),
                acc0.new_zeros(acc0.shape[0], 1), acc0.new_zeros(acc0.shape[0], 1))

    def forward(self, acc: torch.Tensor, gyr: torch.Tensor, dt: torch.Tensor, state=None):
        """``acc``, ``gyr`` (B, T, 3), ``dt`` (B, T) s -> (yaw-free quaternions (B, T, 4), state)."""
        if acc.ndim != 3 or acc.shape[-1] != 3 or gyr.shape != acc.shape or dt.shape != acc.shape[:2]:
            raise ValueError(f"grucf: expected acc, gyr (B, T, 3) and dt (B, T), got {tuple(acc.shape)}, "
                             f"{tuple(gyr.shape)}, {tuple(dt.shape)}")
        q, a_lp, h, bias, g_lp, s_lp, t_rest, t_mem = self.initial_state(acc[:, 0]) if state is None else state
        up = acc.new_tensor([0.0, 0.0, 1.0]).expand(acc.shape[0], 3)
        s_acc, s_dt = NORMALISATION["acc_scale"], NORMALISATION["dt_scale"]
        outs = []
        for k in range(acc.shape[1]):
            a, w, d = acc[:, k], gyr[:, k], dt[:, k:k + 1]
            q = tquat.normalize(tquat.mul(q, _exp_rotvec((w - bias) * d)))
            a_e = _rotate(q, a)
            if self.lp_order == 1:
                a_lp = a_lp + (1.0 - torch.exp(-d / self.tau_acc)) * (a_e - a_lp)
                y = a_lp
            else:
                y1, y2, x1, x2 = a_lp[:, 0:3], a_lp[:, 3:6], a_lp[:, 6:9], a_lp[:, 9:12]
                b0, a1, a2 = _butter2(d, self.tau_acc)
                y = b0 * (a_e + 2.0 * x1 + x2) - a1 * y1 - a2 * y2
                a_lp = torch.cat([y, y1, a_e, x1], dim=-1)
            u = y / y.norm(dim=-1, keepdim=True).clamp_min(1e-9)
            axis = torch.linalg.cross(u, up)                                  # |axis| = sin θ
            sin_t = axis.norm(dim=-1, keepdim=True)
            err = axis * (torch.atan2(sin_t, u[:, 2:3]) / sin_t.clamp_min(1e-12))
            b_r = 1.0 - torch.exp(-d / self.tau_rest)
            g_lp = g_lp + b_r * (w - g_lp)
            s_lp = s_lp + b_r * (a - s_lp)
            dev_g = (w - g_lp).norm(dim=-1, keepdim=True)
            dev_a = (a - s_lp).norm(dim=-1, keepdim=True)
            still = (dev_g < self.rest_gyr) & (dev_a < self.rest_acc)
            t_rest = torch.where(still, t_rest + d, torch.zeros_like(t_rest))
            rest = (t_rest >= self.rest_time).to(acc.dtype)
            x = torch.cat([a * s_acc, w, d * s_dt, u, a.norm(dim=-1, keepdim=True) * s_acc - 1.0,
                           (a_e - y).norm(dim=-1, keepdim=True) * s_acc, dev_g, dev_a * s_acc, rest], dim=-1)
            h = self.cell(x, h)
            out = self.head(h)
            rate = self.max_rate * torch.sigmoid(out[:, :1])
            t_mem = torch.where(rest > 0, (t_mem + d).clamp_max(self.rest_memory),
                                t_mem * torch.exp(-d / self.bias_forget))
            k_rest = rest * torch.sigmoid(out[:, 1:2]) * d / t_mem.clamp_min(1e-9)
            k_i = self.max_ki * torch.sigmoid(out[:, 2:3])
            bias = bias + k_rest * (g_lp - bias) - k_i * d * _rotate(tquat.conj(q), err)
            bias = bias.clamp(-self.max_bias, self.max_bias)
            corr = _exp_rotvec(err * (1.0 - torch.exp(-rate * d)))
            q = tquat.normalize(tquat.mul(corr, q))
            if self.lp_order == 1:
                a_lp = _rotate(corr, a_lp)
            else:
                a_lp = _rotate(corr.unsqueeze(1), a_lp.view(-1, 4, 3)).reshape(-1, 12)
            outs.append(q)
        qs = torch.stack(outs, dim=1)
        return tquat.normalize(tquat.remove_heading(qs)), (q, a_lp, h, bias, g_lp, s_lp, t_rest, t_mem)


def build_network(arch: str, **config: Any) -> nn.Module:
    """A network by declared architecture name (``modela``, ``modelb``, ``modelc``, ``gru``, ``grucf``, or one
    declared by :func:`~.declarations.declare_learned_model`) and its config (over the declared defaults)."""
    return learned_model(arch).build(**config)
