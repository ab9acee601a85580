"""Content hashes of code and files for the result cache and the compiled-kernel cache.

:func:`code_hash` hashes every ``.py`` file a job can run through: the whole package except the
units above the runner (``report``, ``sweep``, ``tuning``, ``training``, ``cli``), which
``tests/test_architecture.py`` keeps from being imported by the lower layers. It is computed once
per process (the code this process imported), so a warm run pays for it once.
:func:`file_sha256` hashes a file's bytes (checkpoints), memoised by (path, size, mtime).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["PACKAGE_DIR", "UPPER_UNITS", "source_files", "source_hash", "code_hash", "file_sha256"]

PACKAGE_DIR = Path(__file__).resolve().parents[1]
#: units of layers 3-5 (docs/architecture.md): no job runs through them
UPPER_UNITS = ("report", "sweep", "tuning", "training", "cli")

_CODE_HASH: dict[Path, str] = {}
_FILE_HASH: dict[tuple[str, int, int], str] = {}


def source_files(root: str | os.PathLike = PACKAGE_DIR) -> list[Path]:
    """The ``.py`` files under the package ``root`` that results depend on, sorted."""
    root = Path(root)
    return sorted(p for p in root.rglob("*.py")
                  if p.relative_to(root).parts[0].removesuffix(".py") not in UPPER_UNITS
                  and "__pycache__" not in p.parts)


def source_hash(root: str | os.PathLike = PACKAGE_DIR) -> str:
    """sha256 (hex) over the relative names and bytes of :func:`source_files` of ``root``."""
    root = Path(root)
    h = hashlib.sha256()
    for p in source_files(root):
        data = p.read_bytes()
        h.update(f"{p.relative_to(root).as_posix()}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def code_hash() -> str:
    """:func:`source_hash` of the imported package, computed once per process (16 hex digits)."""
    if PACKAGE_DIR not in _CODE_HASH:
        _CODE_HASH[PACKAGE_DIR] = source_hash(PACKAGE_DIR)[:16]
    return _CODE_HASH[PACKAGE_DIR]


def file_sha256(path: str | os.PathLike) -> str:
    """sha256 (hex) of a file's bytes; re-read only when its size or mtime changed."""
    path = Path(path).resolve()
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _FILE_HASH:
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        _FILE_HASH[key] = h.hexdigest()
    return _FILE_HASH[key]
