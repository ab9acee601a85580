"""Windows around target samples, and per-sample estimates from strided window outputs.

A window of ``N`` samples for target sample ``k`` covers ``k - past … k + lookahead`` with
``lookahead = N // 2`` and ``past = N - 1 - lookahead`` (N = 100: 49 past samples, the target, 50
future samples; the estimate for ``k`` needs data up to ``k + 50``). Edges: the signal is padded by
repeating its first sample ``past`` times and its last sample ``lookahead`` times, so every
sample, including the first and last, has a full window. Strided inference evaluates the
targets ``0, s, 2s, …`` and always the last sample, and fills the samples in between by slerp.

A network trained at a fixed input rate (``input_rate``, Hz) sees every trial resampled to that
rate (:func:`resample_signal`, the same polyphase filter in training and inference), so its window
spans a fixed duration (100 samples at 100 Hz: 1 s, whatever the sensor's rate); its estimates are
slerped back onto the trial's own timestamps (:func:`from_resampled`).

A network with ``derotate`` sees the accelerometer of every window in the sensor frame of the
window's target sample (:func:`gyro_frame`, :func:`derotate_windows`): the gyroscope is
integrated at the trial's own rate (before any resampling), so that averaging the window's
accelerometer samples averages one vector, gravity plus linear acceleration, instead of a vector
the sensor's rotation smears. The gyroscope channels are left as they are.
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np
import torch

from ...core import quat as Q

__all__ = ["RESAMPLE_LOOKAHEAD", "gyro_frame", "derotate_windows", "network_signals",
           "window_split", "pad_edges", "window_view", "strided_targets", "interpolate_strided", "window_indices",
           "resample_signal", "from_resampled", "resampled_positions"]


def window_split(window: int) -> tuple[int, int]:
    """``(past, lookahead)`` sample counts of a window of ``window`` samples."""
    if window < 1:
        raise ValueError(f"window must be positive, got {window}")
    look = window // 2
    return window - 1 - look, look


def pad_edges(x: np.ndarray, window: int) -> np.ndarray:
    """(N, C) -> (past + N + lookahead, C): repeat the first and last rows (edge padding)."""
    past, look = window_split(window)
    return np.concatenate([np.repeat(x[:1], past, axis=0), x, np.repeat(x[-1:], look, axis=0)], axis=0)


def window_view(padded: torch.Tensor, window: int) -> torch.Tensor:
    """(past + N + lookahead, C) -> (N, window, C) view (no copy): row ``k`` is the window of sample ``k``."""
    return padded.unfold(0, window, 1).transpose(1, 2)


def window_indices(n: int, window: int, targets: np.ndarray) -> np.ndarray:
    """(M, window) indices into an *unpadded* signal of ``n`` samples for the windows of
    ``targets``, with edge samples repeated (equal to windowing :func:`pad_edges`)."""
    past, _ = window_split(window)
    idx = np.asarray(targets)[:, None] - past + np.arange(window)[None, :]
    return np.clip(idx, 0, n - 1)


def strided_targets(n: int, stride: int) -> np.ndarray:
    """Targets ``0, stride, 2·stride, …`` plus the last sample ``n - 1`` (sorted, unique)."""
    if stride < 1:
        raise ValueError(f"stride must be a positive number of samples, got {stride}")
    t = np.arange(0, n, stride)
    if t[-1] != n - 1:
        t = np.append(t, n - 1)
    return t


def interpolate_strided(targets: np.ndarray, q_targets: np.ndarray, n: int) -> np.ndarray:
    """Per-sample (n, 4) quaternions from estimates at sorted ``targets`` (M,), slerped in between."""
    if len(targets) == 1:
        return np.repeat(q_targets, n, axis=0)
    k = np.arange(n)
    j = np.clip(np.searchsorted(targets, k, side="right") - 1, 0, len(targets) - 2)
    u = (k - targets[j]) / (targets[j + 1] - targets[j])
    return Q.slerp(q_targets[j], q_targets[j + 1], u)


#: future samples (at the lower of the two rates) that one resampled sample depends on: the half
#: length of resample_poly's anti-aliasing filter, ``10 · max(up, down)`` samples at ``up · fs``
RESAMPLE_LOOKAHEAD = 10


def resample_signal(x: np.ndarray, fs: float, fs_new: float) -> tuple[np.ndarray, float]:
    """Uniformly sampled (N, C) signal at ``fs`` Hz -> ``(y, fs_out)``: polyphase resampling
    (``scipy.signal.resample_poly``, Kaiser anti-aliasing filter, linear end padding) by the rate
    ratio as a fraction with denominator ≤ 1000 (so ``fs_out`` may differ from ``fs_new`` by that
    rounding); sample ``j`` of ``y`` lies at ``j / fs_out`` s after the first input sample, and the
    last one no later than the last input sample."""
    from scipy.signal import resample_poly  # here: importing scipy.signal takes ~1 s

    ratio = Fraction(float(fs_new) / float(fs)).limit_denominator(1000)
    up, down = ratio.numerator, ratio.denominator
    n_out = (len(x) - 1) * up // down + 1
    return resample_poly(np.asarray(x, dtype=float), up, down, axis=0, padtype="line")[:n_out], float(fs) * up / down


def resampled_positions(t: np.ndarray, fs_out: float, n_out: int) -> tuple[np.ndarray, np.ndarray]:
    """For times ``t`` (s) the resampled sample ``j`` (M,) before each and the fraction ``u`` (M,)
    in [0, 1] towards ``j + 1`` (sample ``j`` of the resampled signal lies at ``t[0] + j / fs_out``)."""
    p = (np.asarray(t, dtype=float) - t[0]) * fs_out
    j = np.clip(np.floor(p).astype(np.int64), 0, max(n_out - 2, 0))
    return j, np.clip(p - j, 0.0, 1.0)


def from_resampled(q: np.ndarray, fs_out: float, t: np.ndarray) -> np.ndarray:
    """Quaternions (M, 4) at the resampled samples -> (len(t), 4) at times ``t`` (slerp)."""
    if len(q) == 1:
        return np.repeat(q, len(t), axis=0)
    j, u = resampled_positions(t, fs_out, len(q))
    return Q.slerp(q[j], q[j + 1], u)


def gyro_frame(acc: np.ndarray, gyr: np.ndarray, dt: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """The specific force in the gyroscope's own frame G: ``(acc_g (N, 3) m/s², q_g (N, 4))``.

    ``q_g`` (sensor -> G) is the strapdown integration of ``gyr`` (rad/s; ``dt`` s, scalar or (N,))
    from the identity at the first sample (:func:`~imubench.core.quat.integrate_gyro`), and
    ``acc_g = q_g ⊗ acc ⊗ q_g*``. G drifts with the gyroscope's bias, but ``q_g[t]* ⊗ q_g[k]``, the
    rotation between two samples, depends only on the gyroscope samples between them, so a window
    expressed in its target sample's frame (:func:`derotate_windows`) carries no drift from before it.
    Float64.
    """
    q = Q.integrate_gyro(Q.identity(), gyr, dt)
    return Q.rotate(q, np.asarray(acc, dtype=float)), q


def network_signals(acc: np.ndarray, gyr: np.ndarray, fs: float, dt: np.ndarray | float, input_rate: float,
                    derotate: bool) -> tuple[np.ndarray, np.ndarray, float, np.ndarray | None]:
    """A uniformly sampled trial's signals as a window network takes them: ``(acc, gyr, fs, frame)``.

    With ``derotate`` the accelerometer is replaced by ``acc_g`` (:func:`gyro_frame`, at ``fs``) and
    ``frame`` is ``q_g`` at every returned sample (else None). With ``input_rate`` > 0 (and not
    ``fs``) both signals are resampled to it (:func:`resample_signal`), and ``frame`` follows by slerp.
    """
    frame = None
    if derotate:
        acc, frame = gyro_frame(acc, gyr, dt)
    if input_rate > 0 and abs(fs - input_rate) > 1e-9 * input_rate:
        acc, fs_out = resample_signal(acc, fs, input_rate)
        gyr, _ = resample_signal(gyr, fs, input_rate)
        if frame is not None:
            frame = from_resampled(frame, fs, np.arange(len(acc)) / fs_out)   # q_g on the new clock
        fs = fs_out
    return acc, gyr, fs, frame


def derotate_windows(acc: torch.Tensor | np.ndarray, frame: np.ndarray) -> torch.Tensor | np.ndarray:
    """Windows of ``acc_g`` (B, N, 3) -> the same specific force in each window's target sample
    frame, ``q_t* ⊗ acc_g ⊗ q_t`` with ``frame`` = ``q_t`` (B, 4), sensor -> G. Same type and
    dtype as ``acc`` (torch or numpy); the rotation matrices are built in float64."""
    R = Q.to_matrix(np.asarray(frame, dtype=float))               # (B, 3, 3), v_G = R v_t
    if isinstance(acc, torch.Tensor):                              # rows: v_t = v_G @ R
        return torch.bmm(acc, torch.from_numpy(R).to(acc.dtype).to(acc.device))
    return np.einsum("bnj,bjk->bnk", acc, R.astype(acc.dtype))
