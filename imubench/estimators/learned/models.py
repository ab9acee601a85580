"""imubench estimators around the learned networks, and the pretrained RIANN.

``modela``, ``modelb``, ``modelc`` (window networks: look-ahead half a window + stride − 1, at the
network's input rate) and ``gru`` (causal, stateful) load a checkpoint: the weights shipped in
``imubench/estimators/learned/weights/`` by default, or any file from ``imubench train``
(``weights=PATH``). All return unit quaternions sensor -> earth with ZYX yaw = 0: attitude
(inclination) only, no heading. ``riann`` runs the published RIANN network (``riann`` package,
ONNX through onnxruntime).

Seen-in-training API (for results tables): ``est.seen_trials()`` -> frozenset of
``"dataset/name"`` keys (or glob patterns such as ``"broad/*"``) that the estimator was trained
or validated on; ``est.saw_trial(key)`` -> bool.
"""
from __future__ import annotations

import dataclasses
import fnmatch
import os
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from ...core import quat as Q
from ...core.codehash import file_sha256
from ...core.errors import UsageError
from ...core.trial import Sensors
from ..base import Estimator, EstimatorTags, Param
from .averages import derotated_averages
from .checkpoint import CheckpointError, load_checkpoint
from .windows import (
    RESAMPLE_LOOKAHEAD,
    derotate_windows,
    from_resampled,
    interpolate_strided,
    network_signals,
    pad_edges,
    strided_targets,
    window_split,
    window_view,
)

#: why a yaw-free network cannot pass the rotation-tracking check
YAW_FREE_REASON = ("yaw-free output (ZYX yaw set to 0 by construction, as in the authors' code): the heading part "
                   "of a rotation about a tilted axis is never followed, so total_aligned cannot be small")

__all__ = ["ModelAEstimator", "ModelBEstimator", "ModelCEstimator", "GRUEstimator", "GatedCFEstimator",
           "RIANNEstimator", "WindowEstimator",
           "WEIGHTS_DIR", "shipped_weights", "resolve_device", "GRUStream", "TrialKeySet"]

class TrialKeySet(frozenset):
    """A frozenset of ``"dataset/name"`` keys whose entries may be glob patterns (``"broad/*"``);
    ``key in s`` matches exact keys and patterns alike."""

    def __contains__(self, key: object) -> bool:
        if frozenset.__contains__(self, key):
            return True
        return isinstance(key, str) and any(fnmatch.fnmatchcase(key, p) for p in self if any(c in p for c in "*?["))


WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
SHIPPED = "shipped"


def shipped_weights(arch: str) -> Path:
    """Path of the checkpoint shipped for ``arch`` (``weights/<arch>.pt`` in the package)."""
    return WEIGHTS_DIR / f"{arch}.pt"


def resolve_device(device: str) -> torch.device:
    """``"auto"`` -> CUDA when available, else CPU; otherwise the named torch device."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"device '{device}' requested but CUDA is not available")
    return dev


class _LearnedBase(Estimator):
    """Checkpoint loading (lazy, cached per instance) and the seen-trials API."""

    arch: ClassVar[str] = ""
    tuning = "trained with `imubench train` (see the checkpoint's metadata and docs/learned.md)"
    packages = ("torch",)

    def _weights_path(self) -> Path:
        w = getattr(self, "weights", SHIPPED)
        if w in (None, "", SHIPPED):
            path = shipped_weights(self.arch)
            if not path.is_file():
                raise CheckpointError(f"no shipped weights for '{self.arch}' ({path}); train them with "
                                      f"`imubench train --model {self.arch} ...` or pass weights=PATH")
            return path
        return Path(os.path.expanduser(str(w)))

    def _load(self) -> tuple[torch.nn.Module, dict[str, Any]]:
        cached = self.__dict__.get("_loaded")
        key = (str(self._weights_path()), str(self.device))
        if cached is None or cached[0] != key:
            net, meta = load_checkpoint(key[0], expected_arch=self.arch)
            net.to(resolve_device(self.device))
            self.__dict__["_loaded"] = cached = (key, net, meta)
        return cached[1], cached[2]

    def cache_token(self) -> str:
        """sha256 of the checkpoint file (the result cache's key: retrained weights, other results)."""
        return file_sha256(self._weights_path())

    @classmethod
    def from_network(cls, net: torch.nn.Module, metadata: dict[str, Any] | None = None, **params: Any) -> _LearnedBase:
        """An estimator around an in-memory network (training-time validation, tests)."""
        est = cls(**params)
        est.__dict__["_loaded"] = ((str(est.weights), str(est.device)), net, dict(metadata or {}))
        # a network given in memory answers for itself, whatever `weights` says
        est._weights_path = lambda: Path(str(est.weights))  # type: ignore[method-assign]
        net.to(resolve_device(est.device))
        return est

    @property
    def metadata(self) -> dict[str, Any]:
        """The checkpoint's metadata (architecture, window, trial lists, validation error, …)."""
        return self._load()[1]

    def seen_trials(self) -> TrialKeySet:
        """``"dataset/name"`` keys of the trials this checkpoint was trained or validated on."""
        meta = self.metadata
        return TrialKeySet(list(meta.get("train_trials", [])) + list(meta.get("val_trials", [])))

    def saw_trial(self, key: str) -> bool:
        """Whether trial ``key`` (``"dataset/name"``) was in this estimator's training or validation set."""
        return key in self.seen_trials()

    def _net(self) -> torch.nn.Module:
        net, _ = self._load()
        net.eval()
        return net


class WindowEstimator(_LearnedBase):
    """A window network run over every sample: batched windows, strided, slerped in between (the base
    of Models A/B/C and of any window model a :class:`~.declarations.LearnedModel` declares: set ``arch``)."""

    #: the shipped weights (2 s windows, derotated accelerometer; docs/learned.md) pass the at-rest checks
    expected_failed_checks: ClassVar[dict[str, str]] = {
        "check_rotation_tracked": YAW_FREE_REASON,
    }

    #: look-ahead of a native-rate 100-sample window (50 ahead) at the default stride 2 (+1); get_tags() has the
    #: loaded network's (the shipped ones, fed at 50 Hz: 1.24 s)
    tags = EstimatorTags(family="learned", causal=False, lookahead_samples=51, trainable=True, estimates_heading=False)
    param_help = {
        "weights": "checkpoint file, or 'shipped' for the package's weights",
        "stride": "evaluate every stride-th sample and slerp in between, samples",
        "device": "'auto' (CUDA if available), 'cpu' or 'cuda[:i]'",
        "batch_size": "windows per forward pass (256: 1.2-1.7x faster on a CPU than 2048, whose activations "
                      "cost ~10^5 page faults per call; outputs unchanged)",
    }
    param_spec = {"weights": Param("str"), "stride": Param("int", 1), "device": Param("str"),
                  "batch_size": Param("int", 1)}

    def __init__(self, weights: str = SHIPPED, stride: int = 2, device: str = "auto", batch_size: int = 256):
        self.weights = weights
        self.stride = stride
        self.device = device
        self.batch_size = batch_size

    def get_tags(self) -> EstimatorTags:
        """The class's tags with the look-ahead of the loaded network's window (loads the checkpoint):
        in samples, or for a network fed at a fixed input rate in seconds (see :meth:`_estimate`)."""
        net = self._load()[0]
        # the window's future half, plus the next strided target that output k is slerped towards
        look = window_split(int(net.window))[1] + int(self.stride) - 1
        rate = float(getattr(net, "input_rate", 0.0))
        if rate > 0:   # plus one resampled sample (slerp back to the trial clock) and the resampling filter
            return dataclasses.replace(type(self).tags, lookahead_samples=0,
                                       lookahead_seconds=(look + 1 + RESAMPLE_LOOKAHEAD) / rate)
        return dataclasses.replace(type(self).tags, lookahead_samples=look)

    @torch.no_grad()
    def _estimate(self, s: Sensors) -> np.ndarray:
        net = self._net()
        rate = float(getattr(net, "input_rate", 0.0))
        acc, gyr, fs, frame = network_signals(s.acc, s.gyr, s.fs, s.dt, rate, bool(getattr(net, "derotate", False)))
        q = self._windows(net, acc, gyr, fs, frame)
        if fs != s.fs:   # a fixed-rate network: map its estimates back onto the trial's clock
            q = from_resampled(q, fs, s.t)
        # slerp between two yaw-free attitudes is not exactly yaw-free: remove the residual (float64)
        return Q.remove_heading(q)

    @torch.no_grad()
    def _windows(self, net: torch.nn.Module, acc_in: np.ndarray, gyr_in: np.ndarray, fs_in: float,
                 frame: np.ndarray | None = None) -> np.ndarray:
        """(N, 4) estimates for signals sampled at ``fs_in`` Hz: strided windows, slerped in between;
        with ``frame`` (N, 4) each accelerometer window is turned into its target sample's frame."""
        dev = next(net.parameters()).device
        window, n = net.window, len(acc_in)
        targets = strided_targets(n, int(self.stride))
        acc = window_view(torch.from_numpy(pad_edges(acc_in, window)).float(), window)
        gyr = window_view(torch.from_numpy(pad_edges(gyr_in, window)).float(), window)
        idx = torch.from_numpy(targets)
        out = []
        for i in range(0, len(targets), int(self.batch_size)):
            j = idx[i:i + int(self.batch_size)]
            fs = torch.full((len(j),), float(fs_in), device=dev)
            a = acc[j] if frame is None else derotate_windows(acc[j], frame[targets[i:i + int(self.batch_size)]])
            out.append(net(a.to(dev), gyr[j].to(dev), fs).double().cpu())
        return interpolate_strided(targets, torch.cat(out).numpy(), n)


class ModelAEstimator(WindowEstimator):
    """Model A (CNN + BiLSTM; Golroudbari & Sabour 2023): yaw-free attitude from 100-sample windows."""

    arch = "modela"


class ModelBEstimator(WindowEstimator):
    """Model B (per-axis BiLSTMs; Golroudbari & Sabour 2023): yaw-free attitude from 100-sample windows."""

    arch = "modelb"


class ModelCEstimator(WindowEstimator):
    """Model C (CNNs + BiLSTM; Golroudbari & Sabour 2023): yaw-free attitude from 100-sample windows."""

    arch = "modelc"


class GRUEstimator(_LearnedBase):
    """RIANN-style GRU trained by imubench: causal, stateful, inputs acc, gyr and dt per sample (the
    shipped one also the derotated accelerometer's Butterworth low-passes, and it blends them:
    ``--net derotate=1 --net blend=1 --net avg_order=2``, docs/learned.md)."""

    expected_failed_checks: ClassVar[dict[str, str]] = {
        "check_static_tilt": "shipped GRU (22 CPU-min training, 286 and 100 Hz data only) leaves 0.68 deg at rest "
                             "at 50 Hz",
        "check_rotation_tracked": YAW_FREE_REASON,
    }

    arch = "gru"
    tags = EstimatorTags(family="learned", causal=True, lookahead_samples=0, trainable=True, estimates_heading=False)
    param_help = {
        "weights": "checkpoint file, or 'shipped' for the package's weights",
        "device": "'auto' (CUDA if available), 'cpu' or 'cuda[:i]'",
        "chunk": "samples per forward call (the state carries over; results do not depend on it)",
    }
    param_spec = {"weights": Param("str"), "device": Param("str"), "chunk": Param("int", 1)}

    def __init__(self, weights: str = SHIPPED, device: str = "auto", chunk: int = 20000):
        self.weights = weights
        self.device = device
        self.chunk = chunk

    @torch.no_grad()
    def _estimate(self, s: Sensors) -> np.ndarray:
        stream = self.stream()
        return stream.update(s.acc, s.gyr, s.dt, chunk=int(self.chunk))

    def stream(self) -> GRUStream:
        """A streaming runner starting from the zero state (feed samples as they arrive)."""
        return GRUStream(self._net())


class GRUStream:
    """Sample-by-sample (or chunk-by-chunk) GRU inference; ``state`` can be read and restored."""

    def __init__(self, net: torch.nn.Module):
        self.net = net
        self.state: torch.Tensor | None = None

    @torch.no_grad()
    def update(self, acc: np.ndarray, gyr: np.ndarray, dt: np.ndarray | float, chunk: int = 20000) -> np.ndarray:
        """acc (T, 3) m/s², gyr (T, 3) rad/s, dt (T,) or scalar s -> (T, 4) yaw-free quaternions."""
        acc = np.atleast_2d(acc)
        gyr = np.atleast_2d(gyr)
        dt = np.broadcast_to(np.asarray(dt, dtype=float), (len(acc),))
        dev = next(self.net.parameters()).device
        out = []
        for i in range(0, len(acc), chunk):
            a = torch.tensor(acc[i:i + chunk], dtype=torch.float32, device=dev)[None]
            g = torch.tensor(gyr[i:i + chunk], dtype=torch.float32, device=dev)[None]
            d = torch.tensor(dt[i:i + chunk], dtype=torch.float32, device=dev)[None]
            q, self.state = self.net(a, g, d, self.state)
            out.append(q[0].double().cpu())
        return torch.cat(out).numpy()


class GatedCFEstimator(_LearnedBase):
    """GRU-gated complementary filter trained by imubench (``grucf``; not from the paper): strapdown
    integration corrected towards low-passed earth-frame gravity, with rest and motion gyroscope-bias
    estimation, at a rate and with bias gains that a GRU cell picks per sample. Causal; inference by
    a numba kernel (float64)."""

    expected_failed_checks: ClassVar[dict[str, str]] = {
        "check_rotation_tracked": YAW_FREE_REASON,
    }

    arch = "grucf"
    tags = EstimatorTags(family="learned", causal=True, lookahead_samples=0, trainable=True, estimates_heading=False)
    param_help = {"weights": "checkpoint file, or 'shipped' for the package's weights"}
    param_spec = {"weights": Param("str")}
    device = "cpu"

    def __init__(self, weights: str = SHIPPED):
        self.weights = weights

    def _estimate(self, s: Sensors) -> np.ndarray:
        net = self._net()
        with torch.no_grad():
            state = [x[0].double().numpy().copy() for x in net.initial_state(torch.tensor(s.acc[:1]))]
        return Q.remove_heading(gatedcf_advance(net, s.acc, s.gyr, s.dt, state))


def gru_advance(net: torch.nn.Module, acc: np.ndarray, gyr: np.ndarray, dt: np.ndarray,
                state: list[np.ndarray]) -> None:
    """``--burn-in`` of a derotated GRU (``--net derotate=1``): advance its derotated averages
    (``state[1]``, (K, 3) m/s², in place) over ``acc`` (N, 3) m/s², ``gyr`` (N, 3) rad/s, ``dt`` (N,) s
    exactly as inference does; the recurrent state ``state[0]`` stays where it is (zero), as the
    plain GRU's does at every sequence start (running the GRU over each trial's prefix would cost
    a pass over the training data per epoch). The averages do not depend on the weights."""
    if not getattr(net, "derotate", False):
        raise UsageError("--burn-in for the gru warms its derotated averages: it needs --net derotate=1")
    _, g = derotated_averages(acc, gyr, dt, net.taus, state[1], order=net.avg_order)
    state[1][...] = g


def gatedcf_advance(net: torch.nn.Module, acc: np.ndarray, gyr: np.ndarray, dt: np.ndarray,
                    state: list[np.ndarray]) -> np.ndarray:
    """Run a :class:`~.networks.GatedCF` network's recursion (numba, float64) over ``acc`` (N, 3)
    m/s², ``gyr`` (N, 3) rad/s, ``dt`` (N,) s from ``state`` (its eight arrays, float64, advanced
    in place); returns the (N, 4) sensor -> earth quaternions (heading not removed)."""
    from .gatedcf_kernel import gatedcf_run
    from .networks import NORMALISATION
    sd = {k: v.detach().cpu().double().numpy() for k, v in net.state_dict().items()}
    cfg = np.array([net.tau_acc, net.max_rate, net.max_bias, net.max_ki, net.tau_rest, net.rest_gyr, net.rest_acc,
                    net.rest_time, net.rest_memory, net.bias_forget, net.lp_order])
    return gatedcf_run(np.ascontiguousarray(acc, dtype=np.float64), np.ascontiguousarray(gyr, dtype=np.float64),
                       np.ascontiguousarray(dt, dtype=np.float64), sd["cell.weight_ih"], sd["cell.weight_hh"],
                       sd["cell.bias_ih"], sd["cell.bias_hh"], sd["head.weight"], sd["head.bias"], cfg,
                       NORMALISATION["acc_scale"], NORMALISATION["dt_scale"], *state)


class RIANNEstimator(Estimator):
    """The pretrained RIANN (Weber, Gühmann & Seel 2021) from the ``riann`` package, via onnxruntime.

    Whole trial in one ONNX call from the zero state, per-sample ``dt`` as third input group.
    RIANN was trained on BROAD trials (Weber et al. 2021), so every BROAD trial counts as seen.
    """

    expected_failed_checks: ClassVar[dict[str, str]] = {
        "check_rotation_tracked": "RIANN's heading is meaningless (6D network): the heading part of a rotation about "
                                  "a tilted axis is not followed, so total_aligned cannot be small",
    }

    tags = EstimatorTags(family="learned", causal=True, lookahead_samples=0, trainable=False, estimates_heading=False)
    param_help = {"onnx_path": "RIANN ONNX file; default: riann.onnx inside the installed riann package"}
    param_spec = {"onnx_path": Param("str", none_ok=True)}
    tuning = "pretrained weights of the riann package (0.2.0), no parameters"
    packages = ("riann", "onnxruntime")
    SEEN: ClassVar[TrialKeySet] = TrialKeySet({"broad/*"})

    def __init__(self, onnx_path: str | None = None):
        self.onnx_path = onnx_path

    def model_path(self) -> Path:
        if self.onnx_path:
            return Path(self.onnx_path)
        import riann  # riann 0.2.0's RIANN() cannot find its own file outside its source tree
        return Path(riann.__file__).resolve().parent / "riann.onnx"

    def cache_token(self) -> str:
        """sha256 of the ONNX file (the result cache's key)."""
        return file_sha256(self.model_path())

    def _session(self):
        sess = self.__dict__.get("_sess")
        if sess is None:
            import onnxruntime as ort
            path = self.model_path()
            if not path.is_file():
                raise FileNotFoundError(f"RIANN model not found at {path}")
            opts = ort.SessionOptions()
            opts.intra_op_num_threads = 1
            opts.inter_op_num_threads = 1
            sess = self.__dict__["_sess"] = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        return sess

    def _estimate(self, s: Sensors) -> np.ndarray:
        sess = self._session()
        inp = np.concatenate([s.acc, s.gyr, s.dt[:, None]], axis=1).astype(np.float32)[None]
        h0 = np.zeros((2, 1, 1, 200), dtype=np.float32)
        q = sess.run(None, {"input": inp, "h0": h0})[0][0].astype(np.float64)
        return q / np.linalg.norm(q, axis=1, keepdims=True)

    def seen_trials(self) -> TrialKeySet:
        """RIANN saw BROAD in training: the pattern ``broad/*`` (``"broad/<any>" in`` it is True)."""
        return self.SEEN

    def saw_trial(self, key: str) -> bool:
        return key in self.seen_trials()
