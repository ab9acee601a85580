"""Provenance: versions, git commit, machine (for manifests), and the code versions of the
result cache (:func:`code_version`) and of training checkpoints (:func:`source_version`)."""
from __future__ import annotations

import hashlib
import inspect
import json
import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import __version__
from ..core.codehash import code_hash, in_package
from ..core.versions import package_version

PACKAGES = ("numpy", "scipy", "pandas", "numba", "torch", "ahrs", "vqf", "filterpy", "riann", "onnxruntime",
            "h5py", "dask", "distributed", "matplotlib", "click", "rich", "tabulate")


#: distributions every job runs through: arrays, compiled kernels and metrics, dataset readers
RESULT_PACKAGES = ("numpy", "numba", "scipy", "pandas", "h5py")

def package_versions() -> dict[str, str | None]:
    return {name: package_version(name) for name in PACKAGES}


_ROOT = Path(__file__).resolve().parents[2]   # the checkout: imubench/runner/provenance.py -> repo
_CODE_VERSIONS: dict[tuple, str] = {}


def _git(*args: str) -> str | None:
    """stdout of ``git -C <checkout> ARGS`` (stripped), None when git fails or is missing."""
    try:
        res = subprocess.run(["git", "-C", str(_ROOT), *args], capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def git_head() -> str | None:
    """Commit of the imubench checkout, None outside git."""
    return _git("rev-parse", "HEAD")


def git_dirty(paths: Sequence[str] = (), untracked: bool = False) -> bool | None:
    """Whether the checkout (or only ``paths``, relative to its root) has uncommitted changes;
    new untracked files count when ``untracked``. None when git cannot tell."""
    out = _git("status", "--porcelain", *(() if untracked else ("--untracked-files=no",)), "--", *paths)
    return None if out is None else bool(out)


def git_commit() -> str | None:
    """Commit of the imubench checkout (with ``+dirty`` if it has changes), None outside git."""
    commit = git_head()
    if commit is None:
        return None
    return commit + ("+dirty" if git_dirty() else "")


def result_packages(*classes: Any) -> tuple[str, ...]:
    """:data:`RESULT_PACKAGES` plus the ``packages`` declared by ``classes`` (an estimator's,
    an adapter's), sorted."""
    return tuple(sorted({*RESULT_PACKAGES, *(p for c in classes for p in getattr(c, "packages", ()))}))


def _outside_source(cls: type) -> str:
    """Source of ``cls``'s module when it lives outside the imubench package (a plugin, a
    notebook); ``""`` inside, where :func:`~imubench.core.codehash.code_hash` covers it."""
    if in_package(cls):
        return ""
    mod = inspect.getmodule(cls)
    for obj in (mod, cls):
        try:
            return inspect.getsource(obj)
        except (OSError, TypeError):
            continue
    return repr(cls)


def code_version(est: Any, adapter: type | None = None) -> str:
    """The result cache's code version of an estimator (16 hex digits): the imubench version, the
    hash of the package code a job runs through (:func:`~imubench.core.codehash.code_hash`), the
    estimator's class, the versions of :func:`result_packages`, and the source of an estimator or
    dataset ``adapter`` class defined outside the package."""
    cls = type(est)
    classes = (cls,) if adapter is None else (cls, adapter)
    versions = tuple((p, package_version(p)) for p in result_packages(*classes))
    memo = (classes, versions, code_hash())
    if memo not in _CODE_VERSIONS:
        payload = [__version__, code_hash(), f"{cls.__module__}.{cls.__qualname__}", versions,
                   [_outside_source(c) for c in classes]]
        _CODE_VERSIONS[memo] = hashlib.sha256(json.dumps(payload).encode()).hexdigest()[:16]
    return _CODE_VERSIONS[memo]


def source_version(*subpackages: str) -> dict[str, Any]:
    """imubench version, hash of the ``.py`` files (names and bytes) of ``subpackages`` (paths
    under ``imubench/``, e.g. ``"training"``), and the git commit with whether those sub-packages
    have changes (untracked files included); the git keys are absent outside git."""
    pkg = _ROOT / "imubench"
    h = hashlib.sha256()
    for p in sorted(p for sub in subpackages for p in (pkg / sub).glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    out: dict[str, Any] = {"imubench": __version__, "source_sha256": h.hexdigest()[:16]}
    commit = git_head()
    if commit is not None:
        out["git_commit"] = commit
        out["git_dirty"] = bool(git_dirty([f"imubench/{sub}" for sub in subpackages], untracked=True))
    return out


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    return {"hostname": platform.node(), "platform": platform.platform(), "python": sys.version.split()[0],
            "cpu": cpu_model(), "cores": os.cpu_count()}


def environment() -> dict[str, Any]:
    return {"imubench": __version__, "git_commit": git_commit(), "packages": package_versions(),
            "machine": machine()}
