"""Installed versions of distributions, looked up once per process (cache keys, manifests)."""
from __future__ import annotations

import re
from importlib.metadata import PackageNotFoundError, distribution

__all__ = ["package_version"]

_VERSIONS: dict[str, str | None] = {}
#: the ``Version`` field of a core-metadata header (METADATA / PKG-INFO)
_VERSION_FIELD = re.compile(r"^Version:[ \t]*(\S+)[ \t]*$", re.MULTILINE)


def package_version(name: str) -> str | None:
    """Installed version of distribution ``name`` (None if absent), looked up once per process.

    The same string as ``importlib.metadata.version``, read from the metadata header with one
    regular expression instead of the email parser that ``Distribution.version`` runs over the
    whole file (about 5x faster over imubench's 17 distributions, which every run looks up)."""
    if name not in _VERSIONS:
        try:
            dist = distribution(name)
        except PackageNotFoundError:
            _VERSIONS[name] = None
        else:
            header = (dist.read_text("METADATA") or dist.read_text("PKG-INFO") or "").split("\n\n", 1)[0]
            found = _VERSION_FIELD.search(header)
            _VERSIONS[name] = found.group(1) if found else dist.version
    return _VERSIONS[name]
