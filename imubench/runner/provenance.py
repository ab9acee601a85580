"""Provenance: versions, git commit, machine (for manifests), and the code versions of the
result cache (:func:`code_version`) and of training checkpoints (:func:`source_version`)."""
from __future__ import annotations

import hashlib
import inspect
import os
import platform
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Sequence

from .. import __version__
from ..core import metrics as metrics_mod

PACKAGES = ("numpy", "scipy", "pandas", "numba", "torch", "ahrs", "vqf", "filterpy", "riann", "onnxruntime",
            "h5py", "dask", "distributed", "matplotlib", "click", "rich", "tabulate")


def package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


_ROOT = Path(__file__).resolve().parents[2]   # the checkout: imubench/runner/provenance.py -> repo
_CODE_VERSIONS: dict[type, str] = {}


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


def code_version(est: Any) -> str:
    """The result cache's code version of an estimator: hash of the imubench version and the
    source of the estimator's module and of :mod:`imubench.core.metrics` (16 hex digits)."""
    cls = type(est)
    if cls not in _CODE_VERSIONS:
        h = hashlib.sha256(__version__.encode())
        for obj in (cls, metrics_mod):
            try:
                h.update(inspect.getsource(inspect.getmodule(obj)).encode())
            except (OSError, TypeError):
                h.update(repr(obj).encode())
        _CODE_VERSIONS[cls] = h.hexdigest()[:16]
    return _CODE_VERSIONS[cls]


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
