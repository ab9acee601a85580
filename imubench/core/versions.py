"""Installed versions of distributions, looked up once per process (cache keys, manifests)."""
from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

__all__ = ["package_version"]

_VERSIONS: dict[str, str | None] = {}


def package_version(name: str) -> str | None:
    """Installed version of distribution ``name`` (None if absent), looked up once per process."""
    if name not in _VERSIONS:
        try:
            _VERSIONS[name] = version(name)
        except PackageNotFoundError:
            _VERSIONS[name] = None
    return _VERSIONS[name]
