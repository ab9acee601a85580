"""The results store: atomic writes and the content-addressed result cache.

Every file of a run directory (its layout: :mod:`imubench.runner.rundir`) and of the cache is
written to a temporary name and renamed (:mod:`imubench.core.atomic`), so no
half-written file is ever read as a result; files get the mode the umask allows (not
``mkstemp``'s 0600). A write that fails raises ``OSError`` naming the file it was writing.
Run-directory files are fsynced before the rename; cache entries are not (one fsync per job
cost 0.65 s over the classical suite): after a power loss a torn entry fails its checksum and
is recomputed.

A cache entry is ``{"imubench_cache": 1, "key": KEY, "sha256": CHECKSUM, "result": {...}}``, the
checksum over the key and the result; an entry that does not verify is ignored (recomputed) and
recorded in :attr:`ResultCache.problems`. Only successful results are stored: a failure is
retried by the next run.
"""
from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..core.atomic import atomic_write_text
from ..core.codehash import CACHE_ENV, default_cache_dir

__all__ = ["CACHE_ENV", "ResultCache", "default_cache_dir"]

ENTRY_FORMAT = 1


def _checksum(key: str, result: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps([key, result], sort_keys=True, default=float).encode()).hexdigest()


class ResultCache:
    """Per-job metrics keyed by (estimator, parameters, code version, trial data hash).

    ``problems``: ``"path: reason"`` for every entry :meth:`get` ignored because it did not verify.
    """

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        self.problems: list[str] = []

    @staticmethod
    def key(estimator: str, params: dict[str, Any], code_version: str, trial_fingerprint: str) -> str:
        payload = json.dumps([estimator, params, code_version, trial_fingerprint], sort_keys=True, default=str)
        return hashlib.sha256(payload.encode()).hexdigest()

    def _path(self, key: str) -> Path:
        return Path(f"{self.root}/{key[:2]}/{key}.json")

    def _read(self, key: str) -> tuple[dict[str, Any] | None, str]:
        """The verified result stored under ``key``, or None and why not ("" when absent)."""
        try:
            raw = self._path(key).read_bytes()
        except (FileNotFoundError, NotADirectoryError):  # no entry (or no cache directory: put says so)
            return None, ""
        except OSError as exc:  # a directory in its place, no permission, an I/O error
            return None, f"unreadable ({exc.strerror or exc})"
        try:
            entry = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            return None, f"not JSON ({type(exc).__name__})"
        if not isinstance(entry, dict) or entry.get("imubench_cache") != ENTRY_FORMAT:
            return None, f"not an imubench cache entry (format {ENTRY_FORMAT})"
        result = entry.get("result")
        if entry.get("key") != key:
            return None, "holds the entry of another key"
        if not isinstance(result, dict) or entry.get("sha256") != _checksum(key, result):
            return None, "checksum mismatch (edited or damaged)"
        return result, ""

    def get(self, key: str, check: Callable[[dict[str, Any]], str | None] | None = None) -> dict[str, Any] | None:
        """The result stored under ``key``, or None. An entry that does not verify, or that
        ``check(result)`` rejects (returns a reason), is recorded in :attr:`problems`."""
        result, problem = self._read(key)
        if result is not None and check is not None:
            problem = check(result) or ""
        if problem:
            self.problems.append(f"{self._path(key)}: {problem}")
            return None
        return result

    def put(self, key: str, result: dict[str, Any]) -> str | None:
        """Store ``result`` under ``key``; returns None, or the reason it could not be written
        (a full or read-only disk never fails the job that computed the result)."""
        entry = {"imubench_cache": ENTRY_FORMAT, "key": key, "sha256": _checksum(key, result), "result": result}
        try:  # no fsync: a torn entry fails its checksum and is recomputed
            atomic_write_text(self._path(key), json.dumps(entry, default=float), durable=False)
        except OSError as exc:
            return str(exc)
        return None
