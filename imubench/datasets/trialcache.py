"""The decoded-trial cache: a trial read from its published files (HDF5, MAT, CSV), validated and
(for the runner) annotated with its physical data checks, kept as one file, so that the next
load of the same files costs a file read instead of the decoding.

A trial is reused only while everything that made it is unchanged. Its key hashes:

- the bytes of the trial's files (:meth:`~imubench.datasets.base.DatasetAdapter.fingerprint`,
  re-read only when a file's stat changed) and of the adapter's :meth:`index_files` (BROAD's
  ``trials.json``), with the files' paths (a trial's ``source`` names them);
- the adapter: its class, name, :meth:`cache_state` (data root, options, catalogue entry) and
  the list of its trial names (a trial's number can depend on its neighbours);
- the code: :func:`~imubench.core.codehash.code_hash` (every adapter, reader, cleanup and check
  of the package), the versions of Python and of the packages that decode files
  (:data:`DECODER_PACKAGES`), and :data:`FORMAT`;
- whether the trial was annotated (:func:`~imubench.datasets.consistency.annotate`).

Adapters defined outside the package (plugins) and adapters without trial files (generated
datasets) are not cached: their code or their inputs are not covered by the key. Entries are
written once, fsynced and renamed into place (never half-written, never changed in place), in
``$IMUBENCH_TRIAL_CACHE`` (``off`` disables the cache), else ``trials/`` next to the result
cache (:func:`~imubench.core.codehash.default_cache_dir`), one per dataset, trial and kind
(annotated or not): a new decode (changed code, data or options) replaces the old entry, so the
folder stays about the size of the decoded data. An entry that cannot be read is decoded again
and overwritten. Removing the folder only costs time.

An entry is a pickle (protocol 5) whose arrays are stored after it, out of band, each on a
64-byte boundary (:data:`MAGIC`, then the table of their offsets and lengths). A load maps the
file read-only and the trial's arrays are views of the mapping: no copy and no fresh pages
(24 BROAD trials, 146 MB: 0.09 s and 35 k page faults read, 4 ms and 0.7 k mapped). Where a
file cannot be mapped it is read. So an entry must never be rewritten in place (a process whose
trial maps it would fault): imubench only renames new entries over old ones and deletes them.
"""
from __future__ import annotations

import glob
import hashlib
import json
import mmap
import os
import pickle
import re
import struct
import sys
import weakref
from pathlib import Path
from typing import TYPE_CHECKING

from ..core.atomic import atomic_write_with
from ..core.codehash import code_hash, default_cache_dir, file_sha256, in_package
from ..core.trial import Trial
from ..core.versions import package_version

if TYPE_CHECKING:
    from .base import DatasetAdapter

__all__ = ["TRIAL_CACHE_ENV", "FORMAT", "DECODER_PACKAGES", "trial_cache_dir", "trial_key", "cached_trial"]

TRIAL_CACHE_ENV = "IMUBENCH_TRIAL_CACHE"
#: version of the entry layout and of what the key hashes
FORMAT = 2
#: an entry's first bytes; then ``<Q`` buffer count, that many ``<QQ`` (offset, length), ``<Q``
#: pickle length, the pickle, and the buffers at their offsets
MAGIC = b"IMUBENCH-TRIAL-2"
_ALIGN = 64
_SUFFIX = ".trial"
#: packages whose version can change what a file decodes to
DECODER_PACKAGES = ("numpy", "scipy", "h5py", "pandas")
_ARRAYS = ("t", "gyr", "acc", "quat_ref", "mag", "eval_mask")
_ADAPTER_PARTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def trial_cache_dir() -> Path | None:
    """``$IMUBENCH_TRIAL_CACHE`` (None when it is ``off``), else ``trials/`` beside the result cache."""
    env = os.environ.get(TRIAL_CACHE_ENV)
    if env is not None and env.strip().lower() in ("off", "0", "no", "false", ""):
        return None
    return Path(env) if env else default_cache_dir().parent / "trials"


def _cacheable(adapter: DatasetAdapter, name: str) -> bool:
    return in_package(type(adapter)) and bool(adapter.trial_files(name))


def _adapter_part(adapter: DatasetAdapter) -> str:
    """The part of the key shared by an adapter's trials (computed once per adapter object)."""
    if adapter not in _ADAPTER_PARTS:
        cls = type(adapter)
        payload = {
            "format": FORMAT, "code": code_hash(), "python": list(sys.version_info[:3]),
            "packages": {p: package_version(p) for p in DECODER_PACKAGES},
            "adapter": f"{cls.__module__}.{cls.__qualname__}", "dataset": adapter.name,
            "state": adapter.cache_state(), "trials": adapter.trial_names(),
            "index": [[os.path.abspath(p), file_sha256(p)] for p in adapter.index_files()],
        }
        _ADAPTER_PARTS[adapter] = json.dumps(payload, sort_keys=True, default=str)
    return _ADAPTER_PARTS[adapter]


def trial_key(adapter: DatasetAdapter, name: str, annotated: bool) -> str:
    """The cache key (sha256 hex) of trial ``name`` as ``adapter`` loads it (module docstring)."""
    payload = [_adapter_part(adapter), name, adapter.fingerprint(name),
               [os.path.abspath(p) for p in adapter.trial_files(name)], annotated]
    return hashlib.sha256(json.dumps(payload).encode()).hexdigest()


def _safe(name: str) -> str:
    """``name`` as one file-name component (other characters become ``_``)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


def _encode(key: str, trial: Trial) -> list:
    """The entry's byte strings in file order (module docstring: the layout)."""
    buffers: list[pickle.PickleBuffer] = []
    head = pickle.dumps({"key": key, "trial": trial}, protocol=5, buffer_callback=buffers.append)
    raws = [b.raw() for b in buffers]
    table = struct.calcsize("<Q") * 2 + struct.calcsize("<QQ") * len(raws)
    pos = len(MAGIC) + table + len(head)
    spans, parts = [], []
    for raw in raws:
        pad = -pos % _ALIGN
        parts += [b"\0" * pad, raw]
        spans.append((pos + pad, raw.nbytes))
        pos += pad + raw.nbytes
    header = struct.pack("<Q", len(raws)) + b"".join(struct.pack("<QQ", *sp) for sp in spans)
    return [MAGIC, header, struct.pack("<Q", len(head)), head, *parts]


def _decode(data) -> dict:
    """The entry in ``data`` (a mapping or bytes): its arrays are views of ``data``. Raises on a
    foreign, truncated or inconsistent file (every span is checked against its size first)."""
    view = memoryview(data)
    if bytes(view[:len(MAGIC)]) != MAGIC:
        raise ValueError("not a trial cache entry")
    pos = len(MAGIC)
    (count,) = struct.unpack_from("<Q", view, pos)
    if count > len(view) // 16:
        raise ValueError("bad buffer count")
    spans = [struct.unpack_from("<QQ", view, pos + 8 + 16 * i) for i in range(count)]
    pos += 8 + 16 * count
    (n_head,) = struct.unpack_from("<Q", view, pos)
    pos += 8
    if pos + n_head > len(view) or any(o < pos + n_head or o + n > len(view) for o, n in spans):
        raise ValueError("truncated entry")
    return pickle.loads(view[pos:pos + n_head], buffers=[view[o:o + n] for o, n in spans])


def _read(path: Path, key: str) -> Trial | None:
    try:
        with open(path, "rb") as fh:
            try:
                data = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            except (OSError, ValueError):  # an empty file, or a file system without mappings
                data = fh.read()
        entry = _decode(data)
    except FileNotFoundError:
        return None
    except Exception:  # noqa: BLE001  (unreadable or foreign entry: decode again)
        return None
    if not (isinstance(entry, dict) and entry.get("key") == key and isinstance(entry.get("trial"), Trial)):
        return None
    trial = entry["trial"]
    for field in _ARRAYS:
        arr = getattr(trial, field)
        if arr is not None:
            arr.setflags(write=False)
    return trial


def _write(path: Path, key: str, trial: Trial) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            for part in _encode(key, trial):
                fh.write(part)
            fh.flush()
            os.fsync(fh.fileno())
    try:
        atomic_write_with(path, write)
    except OSError:
        pass  # a cache that cannot be written only costs time


def cached_trial(adapter: DatasetAdapter, name: str, annotated: bool = False) -> Trial:
    """Trial ``name`` of ``adapter`` (with ``meta["data_checks"]`` when ``annotated``), from the
    cache when its key matches, else loaded (and annotated) and stored. The files' digests go to
    the process's hash memo; a caller that loads many trials saves it once
    (:meth:`~imubench.core.codehash.HashMemo.save`), so the next process only stats them."""
    from .consistency import annotate

    root = trial_cache_dir()
    if root is None or not _cacheable(adapter, name):
        trial = adapter.load_trial(name)
        return annotate(trial) if annotated else trial
    key = trial_key(adapter, name, annotated)
    stem = f"{_safe(name)}.{'annotated' if annotated else 'raw'}"
    path = root / _safe(adapter.name) / f"{stem}.{key[:24]}{_SUFFIX}"
    trial = _read(path, key)
    if trial is None:
        trial = adapter.load_trial(name)
        if annotated:
            trial = annotate(trial)
        _write(path, key, trial)
        # one entry per trial and kind (older layouts, ``.pickle``, too)
        for old in path.parent.glob(f"{glob.escape(stem)}.*"):
            if old != path and old.suffix in (_SUFFIX, ".pickle"):
                try:
                    old.unlink(missing_ok=True)
                except OSError:  # mapped by another process on a system that forbids it
                    pass
    return trial
