"""The results store: atomic writes and the content-addressed result cache.

Every file of a run directory (its layout: :mod:`imubench.runner.rundir`) and of the cache is
written to a temporary name and renamed, so no half-written file is ever read as a result.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["ResultCache", "atomic_write_bytes", "atomic_write_text", "default_cache_dir"]

CACHE_ENV = "IMUBENCH_CACHE"


def default_cache_dir() -> Path:
    """``$IMUBENCH_CACHE``, else ``~/.cache/imubench/results``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path.home() / ".cache" / "imubench" / "results"


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file next to ``path``, fsync it, rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    atomic_write_bytes(path, text.encode())


class ResultCache:
    """Per-job metrics keyed by (estimator, parameters, code version, trial data hash)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    @staticmethod
    def key(estimator: str, params: dict[str, Any], code_version: str, trial_fingerprint: str) -> str:
        payload = json.dumps([estimator, params, code_version, trial_fingerprint], sort_keys=True, default=str)
        return hashlib.sha256(payload.encode()).hexdigest()

    def _path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        path = self._path(key)
        try:
            with open(path) as fh:
                return json.load(fh)
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def put(self, key: str, result: dict[str, Any]) -> None:
        atomic_write_text(self._path(key), json.dumps(result, default=float))
