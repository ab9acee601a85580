"""Checkpoint files: network weights plus metadata, loaded without unpickling arbitrary objects.

A checkpoint is a ``torch.save`` of a plain dict of tensors and strings::

    {"format": "imubench-checkpoint", "format_version": 1, "arch": "modelb",
     "metadata": "<JSON>", "state_dict": {name: tensor}, "weights_sha256": "<hex>"}

read back with ``torch.load(..., weights_only=True)`` (tensors, dicts, strings and numbers only).
``metadata`` holds the architecture config, window, normalisation, the exact trial keys trained
and validated on, the code version and the validation error (see ``docs/learned.md``).
``weights_sha256`` covers every tensor (name, dtype, shape, bytes), so flipped bits are caught
even where the file still unpickles. Every problem raises :class:`CheckpointError` naming the
file and what is wrong.
"""
from __future__ import annotations

import hashlib
import json
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from ...core.atomic import atomic_write_with
from .declarations import learned_model_names
from .networks import build_network

__all__ = ["CheckpointError", "save_checkpoint", "load_checkpoint", "read_checkpoint", "weights_digest",
           "FORMAT", "FORMAT_VERSION"]

FORMAT = "imubench-checkpoint"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file is missing, corrupted, of another format or for another network."""


def weights_digest(state_dict: dict[str, torch.Tensor]) -> str:
    """sha256 over the tensors of a state dict (sorted names, dtype, shape, raw bytes)."""
    h = hashlib.sha256()
    for k in sorted(state_dict):
        t = state_dict[k].detach().cpu().contiguous()
        h.update(k.encode())
        h.update(str(t.dtype).encode())
        h.update(repr(tuple(t.shape)).encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _atomic_save(obj: Any, path: Path) -> None:
    atomic_write_with(path, lambda tmp: torch.save(obj, tmp))


def save_checkpoint(path: str | os.PathLike, net: torch.nn.Module, metadata: dict[str, Any],
                    extra: dict[str, Any] | None = None) -> Path:
    """Write ``net``'s weights and ``metadata`` (JSON-serialisable) atomically to ``path``.

    ``extra``: additional weights-only-safe entries (the trainer's optimizer state for resume).
    """
    path = Path(path)
    arch = getattr(net, "arch", "")
    if arch not in learned_model_names():
        raise CheckpointError(f"{path}: cannot save a network without a known architecture (got {arch!r})")
    sd = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
    meta = dict(metadata)
    meta.setdefault("arch", arch)
    meta.setdefault("config", net.config())
    obj = {"format": FORMAT, "format_version": FORMAT_VERSION, "arch": arch,
           "metadata": json.dumps(meta, sort_keys=True, default=_json_default), "state_dict": sd,
           "weights_sha256": weights_digest(sd)}
    if extra:
        obj.update(extra)
    _atomic_save(obj, path)
    return path


def _json_default(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"metadata value of type {type(o).__name__} is not JSON-serialisable")


def read_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """The checked raw content of a checkpoint file; ``metadata`` parsed into a dict."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        obj = torch.load(path, map_location=map_location, weights_only=True)
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, pickle.UnpicklingError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{path}: not a readable checkpoint (corrupted or truncated file?): "
                              f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from exc
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an imubench checkpoint (no '{FORMAT}' header)")
    if obj.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format version {obj.get('format_version')!r}, "
                              f"this imubench reads version {FORMAT_VERSION}")
    sd = obj.get("state_dict")
    if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise CheckpointError(f"{path}: checkpoint has no valid state_dict")
    digest = weights_digest(sd)
    if digest != obj.get("weights_sha256"):
        raise CheckpointError(f"{path}: weights checksum mismatch (file corrupted): stored "
                              f"{str(obj.get('weights_sha256'))[:12]}…, computed {digest[:12]}…")
    try:
        obj["metadata"] = json.loads(obj["metadata"])
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: checkpoint metadata is missing or not valid JSON ({exc})") from exc
    return obj


def load_checkpoint(path: str | os.PathLike, expected_arch: str | None = None,
                    map_location: str | torch.device = "cpu") -> tuple[torch.nn.Module, dict[str, Any]]:
    """Rebuild the network of a checkpoint: ``(net in eval mode, metadata)``.

    ``expected_arch``: raise :class:`CheckpointError` if the file holds another architecture.
    """
    path = Path(path)
    obj = read_checkpoint(path, map_location)
    arch, meta = obj.get("arch"), obj["metadata"]
    if expected_arch is not None and arch != expected_arch:
        raise CheckpointError(f"{path}: checkpoint is for architecture '{arch}', expected '{expected_arch}'")
    if arch not in learned_model_names():
        raise CheckpointError(f"{path}: unknown architecture '{arch}' (known: {', '.join(learned_model_names())})")
    try:
        net = build_network(arch, **meta.get("config", {}))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: config {meta.get('config')} does not build a '{arch}' network: {exc}") from exc
    try:
        net.load_state_dict(obj["state_dict"], strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not match the '{arch}' network built from its config: "
                              f"{' '.join(str(exc).split())[:400]}") from exc
    net.eval()
    return net, meta
