"""Files written whole or not at all: a temporary file next to the target, renamed over it.

A reader never sees a half-written file; a write that fails raises ``OSError`` naming the file
it was writing and leaves no temporary file behind; files get the mode the umask allows (not
``mkstemp``'s 0600). Used by the run directories and result cache (:mod:`imubench.runner.store`),
the decoded-trial cache and the hash memo.
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_with", "file_mode"]


def file_mode() -> int:
    """0o666 minus this process's umask: the mode ``open()`` would give a new file."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_with(path: Path, write: Callable[[str], None]) -> None:
    """Call ``write(tmp)`` on a temporary file next to ``path`` (mode from the umask), then rename
    it to ``path``. Any ``OSError`` is raised again naming ``path``; no temporary file is left."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.fchmod(fd, file_mode())
        os.close(fd)
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_bytes(path: Path, data: bytes, durable: bool = True) -> None:
    """Write ``data`` to a temporary file next to ``path``, fsync it (``durable``), rename it to
    ``path``. Without the fsync a crash of the machine (not of the process) can leave the file
    empty or partly written: only for files whose checksum catches that (cache entries)."""
    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
    atomic_write_with(path, write)


def atomic_write_text(path: Path, text: str, durable: bool = True) -> None:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    atomic_write_bytes(path, text.encode(), durable)
