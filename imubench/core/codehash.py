"""Content hashes of code and files for the result cache and the compiled-kernel cache, and the
memo that lets a warm run skip re-reading unchanged files.

:func:`code_hash` hashes every ``.py`` file a job can run through: the whole package except the
units above the runner (``report``, ``sweep``, ``tuning``, ``training``, ``cli``), which
``tests/test_architecture.py`` keeps from being imported by the lower layers. It is computed once
per process (the code this process imported).
:func:`file_sha256` hashes a file's bytes (checkpoints).

:class:`HashMemo` remembers each digest with the ``stat`` of the files it was computed from
(size, mtime, ctime, inode, device, in ns) in ``hashes.memo`` (:func:`memo_path`); a digest is
reused only while every one of its files stats the same, so an edit, a ``touch``, a restored
mtime (ctime changes) or a file replaced by another (inode) recomputes it. A file changed less
than :data:`RACY_NS` before it was hashed is not remembered (a second write within the file
system's timestamp granularity would look unchanged). The memo never decides what a digest
*is*: a hit returns exactly what hashing the bytes gave, and losing the file only costs time.
Known limit: content changed with size, mtime and ctime all kept (a clock set back, a file
system that fakes ctime) is not seen; deleting it forgets everything.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from .atomic import atomic_write_text

__all__ = ["PACKAGE_DIR", "UPPER_UNITS", "CACHE_ENV", "HASH_MEMO_ENV", "RACY_NS", "default_cache_dir",
           "memo_path", "HashMemo", "hash_memo", "in_package", "source_files", "source_hash", "code_hash",
           "file_sha256"]

PACKAGE_DIR = Path(__file__).resolve().parents[1]
#: units of layers 3-5 (docs/architecture.md): no job runs through them
UPPER_UNITS = ("report", "sweep", "tuning", "training", "cli")
CACHE_ENV = "IMUBENCH_CACHE"
HASH_MEMO_ENV = "IMUBENCH_HASH_MEMO"
#: a file whose mtime or ctime is this recent when it is hashed (ns) is not remembered
RACY_NS = 2_000_000_000
#: entries kept in the memo file (the most recently added)
MAX_ENTRIES = 20_000
MEMO_FORMAT = 1

_CODE_HASH: list[str] = []


def default_cache_dir() -> Path:
    """The result cache: ``$IMUBENCH_CACHE``, else ``~/.cache/imubench/results``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path.home() / ".cache" / "imubench" / "results"


def memo_path() -> Path:
    """``$IMUBENCH_HASH_MEMO``, else ``hashes.memo`` in :func:`default_cache_dir`."""
    env = os.environ.get(HASH_MEMO_ENV)
    return Path(env) if env else default_cache_dir() / "hashes.memo"


def _stat(path: Path) -> list[int]:
    st = path.stat()
    return [st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino, st.st_dev]


def _entries_checksum(entries: dict) -> str:
    return hashlib.sha256(json.dumps(entries, sort_keys=True).encode()).hexdigest()


class HashMemo:
    """Digests by the ``stat`` of their files, kept in a JSON file (``path``) between processes.

    ``digest(kind, files, compute)`` returns ``compute()`` (a hex digest of those files), from
    the memo when ``kind``, the file list and every file's stat match what was stored.
    :meth:`save` writes the new entries (atomically, merged with the file's current ones); a
    memo file that does not verify (its checksum, its format) is ignored.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._entries: dict[str, dict] | None = None
        self._new: dict[str, dict] = {}
        self.computed = 0  #: digests computed (memo misses) in this process

    def _read(self) -> dict[str, dict]:
        try:
            data = json.loads(self.path.read_bytes().decode("utf-8"))
        except (OSError, UnicodeDecodeError, ValueError):
            return {}
        if not isinstance(data, dict) or data.get("imubench_hash_memo") != MEMO_FORMAT:
            return {}
        entries = data.get("entries")
        if not isinstance(entries, dict) or data.get("sha256") != _entries_checksum(entries):
            return {}
        return entries

    @property
    def entries(self) -> dict[str, dict]:
        if self._entries is None:
            self._entries = self._read()
        return self._entries

    def digest(self, kind: str, files: Sequence[str | os.PathLike], compute: Callable[[], str]) -> str:
        """``compute()``'s digest of ``files`` (in order) for ``kind`` (what is hashed and how:
        the scheme), remembered while the files (by absolute path) stat the same."""
        paths = [Path(os.path.abspath(p)) for p in files]
        key = json.dumps([kind, [str(p) for p in paths]])
        stats = [_stat(p) for p in paths]  # before reading: a write while hashing changes them
        entry = self.entries.get(key)
        if isinstance(entry, dict) and entry.get("stat") == stats and isinstance(entry.get("digest"), str):
            return entry["digest"]
        value = compute()
        self.computed += 1
        now = time.time_ns()
        if all(now - max(s[1], s[2]) > RACY_NS for s in stats):
            self.entries[key] = self._new[key] = {"stat": stats, "digest": value}
        return value

    def save(self) -> None:
        """Write the entries added since the last save (merged into the file's); a memo that
        cannot be written is skipped (it only saves time)."""
        if not self._new:
            return
        entries = {**self._read(), **self._new}
        if len(entries) > MAX_ENTRIES:
            entries = dict(list(entries.items())[-MAX_ENTRIES:])
        text = json.dumps({"imubench_hash_memo": MEMO_FORMAT, "sha256": _entries_checksum(entries),
                           "entries": entries})
        try:
            atomic_write_text(self.path, text, durable=False)  # its checksum catches a torn file
            self._new = {}
        except OSError:
            pass


_MEMOS: dict[Path, HashMemo] = {}


def hash_memo() -> HashMemo:
    """This process's :class:`HashMemo` of :func:`memo_path`."""
    path = memo_path()
    if path not in _MEMOS:
        _MEMOS[path] = HashMemo(path)
    return _MEMOS[path]


def in_package(cls: type) -> bool:
    """Whether ``cls`` is defined in a module of the imubench package (so :func:`code_hash`
    covers its source), not in a plugin, a notebook or a test."""
    path = getattr(sys.modules.get(cls.__module__), "__file__", None)
    return bool(path) and Path(path).resolve().is_relative_to(PACKAGE_DIR)


def source_files(root: str | os.PathLike = PACKAGE_DIR) -> list[Path]:
    """The ``.py`` files under the package ``root`` that results depend on, sorted."""
    root = Path(root)
    return sorted(p for p in root.rglob("*.py")
                  if p.relative_to(root).parts[0].removesuffix(".py") not in UPPER_UNITS
                  and "__pycache__" not in p.parts)


def source_hash(root: str | os.PathLike = PACKAGE_DIR) -> str:
    """sha256 (hex) over the relative names and bytes of :func:`source_files` of ``root``."""
    root = Path(root).resolve()
    files = source_files(root)

    def compute() -> str:
        h = hashlib.sha256()
        for p in files:
            data = p.read_bytes()
            h.update(f"{p.relative_to(root).as_posix()}\0{len(data)}\0".encode())
            h.update(data)
        return h.hexdigest()
    return hash_memo().digest(f"source:{root}", files, compute)


def code_hash() -> str:
    """:func:`source_hash` of the imported package, computed once per process (16 hex digits)."""
    if not _CODE_HASH:
        _CODE_HASH.append(source_hash(PACKAGE_DIR)[:16])
    return _CODE_HASH[0]


def _sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def file_sha256(path: str | os.PathLike) -> str:
    """sha256 (hex) of a file's bytes (:class:`HashMemo`: re-read only when its stat changed)."""
    path = Path(path).resolve()
    return hash_memo().digest("sha256", [path], lambda: _sha256_of(path))
