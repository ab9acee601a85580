"""Training tasks: how the batches of an epoch are drawn and scored for each network family.

- :class:`WindowTask` (Models A/B/C): a random subset of window targets per epoch, in batches of
  windows sorted by position; the loss compares the window's one attitude with its reference.
  With ``augment_rotation`` each window is seen by a randomly turned virtual sensor
  (:func:`rotate_sensor_frame`), so the training attitudes are not only those of the recordings.
- :class:`SequenceTask` (GRU, gated CF): random sequence starts per epoch; the loss is over every
  valid sample, backpropagated in ``tbptt`` chunks; optional start states (``burn_in``,
  ``init_from_reference``). ``augment_rotation`` turns each sequence's sensor frame by one random
  rotation (constant over the sequence, as a sensor mounted differently would be).

Both draw only from the ``numpy.random.Generator`` they are given, so the loop's seeding alone
fixes the batch order.
"""
from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import torch

from ..core import quat as Q
from ..core.errors import UsageError
from ..estimators.learned.losses import get_loss
from .config import TrainConfig
from .data import TrainingSet

__all__ = ["WindowTask", "SequenceTask", "make_task", "check_finite"]


class WindowTask:
    """Windows (Models A/B/C): ``batches`` yields ``(acc, gyr, fs, q)`` of sorted window targets."""

    def __init__(self, cfg: TrainConfig, data: TrainingSet, window: int):
        self.cfg, self.data, self.window = cfg, data, window
        self.targets = data.window_targets(cfg.stride)
        if len(self.targets) == 0:
            raise ValueError("no training windows: no sample with a valid reference")
        self.per_epoch = min(cfg.windows_per_epoch or len(self.targets), len(self.targets))
        self.loss_fn = get_loss(cfg.loss)

    @property
    def n_batches(self) -> int:
        return math.ceil(self.per_epoch / self.cfg.effective_batch_size)

    @property
    def seen_per_epoch(self) -> int:
        """Training windows per epoch."""
        return self.per_epoch

    def batches(self, rng: np.random.Generator, net: torch.nn.Module | None = None) -> Iterator:
        order = rng.permutation(len(self.targets))[: self.per_epoch]
        bs = self.cfg.effective_batch_size
        for i in range(0, len(order), bs):
            batch = self.data.window_batch(np.sort(self.targets[order[i:i + bs]]), self.window)
            if self.cfg.augment_rotation > 0:
                batch = rotate_sensor_frame(batch, random_rotations(rng, len(batch[0]), self.cfg.augment_rotation))
            yield batch

    def loss(self, net: torch.nn.Module, batch, device: torch.device) -> torch.Tensor:
        acc, gyr, fs, q = (b.to(device) for b in batch)
        return self.loss_fn(net(acc, gyr, fs), q)

    def train_step(self, net: torch.nn.Module, batch, device: torch.device) -> torch.Tensor:
        """Forward and backward of one batch; returns the (detached) loss."""
        loss = self.loss(net, batch, device)
        check_finite(loss)
        loss.backward()
        return loss.detach()


class SequenceTask:
    """Sequences (GRU, gated CF): ``batches`` yields ``(acc, gyr, dt, q, valid, state)``."""

    def __init__(self, cfg: TrainConfig, data: TrainingSet):
        self.cfg, self.data = cfg, data
        self.count = cfg.sequences_per_epoch or max(1, data.n_samples // cfg.seq_len)
        self.loss_fn = get_loss(cfg.loss)

    @property
    def n_batches(self) -> int:
        return math.ceil(self.count / self.cfg.effective_batch_size)

    @property
    def seen_per_epoch(self) -> int:
        """Training samples per epoch (sequences × seq_len, warm-up included)."""
        return self.count * self.cfg.seq_len

    def batches(self, rng: np.random.Generator, net: torch.nn.Module | None = None) -> Iterator:
        """Batches ``(acc, gyr, dt, q, valid, state)`` of the epoch; ``state`` is None (the network's
        initial state) or, with ``burn_in``, the state ``net`` (as it is now) reaches before each sequence."""
        starts = self.data.sequence_starts(rng, self.cfg.seq_len, self.count)
        states = self.prefix_states(net, starts) if self.cfg.burn_in else None
        bs = self.cfg.effective_batch_size
        for i in range(0, len(starts), bs):
            acc, gyr, dt, q, valid = self.data.sequence_batch(starts[i:i + bs], self.cfg.seq_len)
            valid[:, : self.cfg.warmup] = False
            if self.cfg.augment_rotation > 0:
                acc, gyr, q = turn_sensor(acc, gyr, q, random_rotations(rng, len(acc), self.cfg.augment_rotation))
            state = None if states is None else tuple(torch.from_numpy(x[i:i + bs]) for x in states)
            yield acc, gyr, dt, q, valid, state

    def prefix_states(self, net: torch.nn.Module, starts: np.ndarray) -> list[np.ndarray]:
        """grucf state (float32 arrays, one row per start) after running ``net`` without gradient
        over its trial from the first sample up to, not including, each global index in ``starts``."""
        p, advance = self.data.p, self.cfg.spec.advance_function()
        rows: list[list[np.ndarray] | None] = [None] * len(starts)
        with torch.no_grad():
            for t0 in np.unique(p.start[starts]):
                mine = np.flatnonzero(p.start[starts] == t0)
                mine = mine[np.argsort(starts[mine], kind="stable")]
                init = net.initial_state(torch.from_numpy(p.acc[t0:t0 + 1]).double())
                state = [x[0].double().cpu().numpy().copy() for x in init]
                k = t0
                for j in mine:
                    s = int(starts[j])
                    if s > k:
                        advance(net, p.acc[k:s], p.gyr[k:s], p.dt[k:s], state)
                        k = s
                    rows[j] = [x.copy() for x in state]
        return [np.stack([r[i] for r in rows]).astype(np.float32) for i in range(len(rows[0]))]

    @staticmethod
    def _on(batch, device: torch.device):
        """A batch's tensors and start state (or None) on ``device``."""
        state = None if batch[5] is None else tuple(x.to(device) for x in batch[5])
        return (*(b.to(device) for b in batch[:5]), state)

    def loss(self, net: torch.nn.Module, batch, device: torch.device) -> torch.Tensor:
        acc, gyr, dt, q, valid, state = self._on(batch, device)
        pred, _ = net(acc, gyr, dt, state)
        return self.loss_fn(pred[valid], q[valid])

    def train_step(self, net: torch.nn.Module, batch, device: torch.device) -> torch.Tensor:
        """Forward and backward of one batch of sequences, truncated every ``tbptt`` samples
        (the state carries over, detached); the gradient is that of the loss over all valid samples."""
        acc, gyr, dt, q, valid, state = self._on(batch, device)
        chunk = self.cfg.tbptt if 0 < self.cfg.tbptt < acc.shape[1] else acc.shape[1]
        n_valid = valid.sum().clamp_min(1)
        total = torch.zeros((), device=device)
        if self.cfg.init_from_reference:
            if not hasattr(net, "initial_state"):
                raise UsageError("init_from_reference needs a network with a settable initial attitude, "
                                 f"not {self.cfg.model}")
            acc_state = net.initial_state(acc[:, 0])
            have = q[:, 0].norm(dim=-1, keepdim=True) > 0.5          # a missing reference is a zero row
            ref_state = net.initial_state(acc[:, 0], q0=torch.where(have, q[:, 0], acc_state[0]))
            state = tuple(torch.where(have, r, a) for r, a in zip(ref_state, acc_state, strict=True))
        for i in range(0, acc.shape[1], chunk):
            sl = slice(i, i + chunk)
            pred, state = net(acc[:, sl], gyr[:, sl], dt[:, sl], state)
            v = valid[:, sl]
            if v.any():
                loss = self.loss_fn(pred[v], q[:, sl][v]) * (v.sum() / n_valid)
                check_finite(loss)
                loss.backward()
                total = total + loss.detach()
            state = tuple(x.detach() for x in state) if isinstance(state, tuple) else state.detach()
        return total


def random_rotations(rng: np.random.Generator, n: int, max_deg: float) -> np.ndarray:
    """``n`` unit quaternions ``w, x, y, z``: axes uniform on the sphere, angles uniform in
    ``[0, max_deg]`` degrees."""
    axes = rng.normal(size=(n, 3))
    angles = np.radians(rng.uniform(0.0, max_deg, size=n))
    return Q.from_axis_angle(axes, angles)


def turn_sensor(acc: torch.Tensor, gyr: torch.Tensor, q: torch.Tensor,
                r: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Readings and yaw-free attitudes as a virtual sensor would record them whose frame s' is turned
    by ``r`` (one quaternion s' -> s per window or sequence, the leading axis) against the real one,
    at the same place: readings ``r* ⊗ v ⊗ r``, attitude ``q ⊗ r`` with its ZYX yaw removed (removing
    yaw before or after ``⊗ r`` gives the same; a missing reference, a zero row, stays zero).
    ``acc``, ``gyr``: (B, ..., 3); ``q``: (B, 4) or (B, T, 4). Computed in float64, returned in float32."""
    def per_row(x: np.ndarray, ndim: int) -> np.ndarray:   # one quaternion per leading row, broadcast over the rest
        return x.reshape((len(x),) + (1,) * (ndim - 2) + (4,))

    rc = per_row(Q.conj(r), acc.dim())
    acc2, gyr2 = Q.rotate(rc, acc.double().numpy()), Q.rotate(rc, gyr.double().numpy())
    q2 = Q.remove_heading(Q.mul(q.double().numpy(), per_row(r, q.dim())))
    return (torch.from_numpy(acc2).float(), torch.from_numpy(gyr2).float(), torch.from_numpy(q2).float())


def rotate_sensor_frame(batch: tuple[torch.Tensor, ...], r: np.ndarray) -> tuple[torch.Tensor, ...]:
    """The windows ``(acc, gyr, fs, q)`` of a batch seen by sensors turned by ``r``
    (:func:`turn_sensor`, one rotation per window)."""
    acc, gyr, fs, q = batch
    acc2, gyr2, q2 = turn_sensor(acc, gyr, q, r)
    return acc2, gyr2, fs, q2


def check_finite(loss: torch.Tensor) -> None:
    """Stop on a NaN/inf loss (a diverging run), with the usual remedy."""
    if not torch.isfinite(loss):
        raise FloatingPointError("non-finite training loss; lower --lr")


def make_task(cfg: TrainConfig, data: TrainingSet, window: int | None) -> WindowTask | SequenceTask:
    """The task of ``cfg.model``'s family; ``window`` is the network's window (unused for sequences)."""
    return SequenceTask(cfg, data) if cfg.is_sequence else WindowTask(cfg, data, window)
