"""Dataset catalogues: which datasets exist, their citation, licence, sources, splits, options, and
the data root.

Catalogues are TOML files of one schema (``[settings]``, ``[datasets.NAME]``), read in this order;
a later ``[datasets.NAME]`` replaces an earlier one as a whole, a later ``[settings]`` key an
earlier one:

1. the built-in catalogue, ``imubench/datasets.toml`` inside the package (in a source checkout a
   symlink to the repository's top-level ``datasets.toml``, the one copy); ``$IMUBENCH_DATASETS_TOML``
   names a file that replaces it;
2. ``$IMUBENCH_CATALOG``: a list of files separated by :data:`os.pathsep`;
3. ``imubench.toml`` in the current directory;
4. the files of ``--catalog FILE`` (:func:`use_catalogs`), in the order given.

Relative paths in a catalogue (``[settings] data_root``; a dataset's ``path`` outside the
built-in catalogue) are relative to the folder of the file that holds them.
"""
from __future__ import annotations

import os
import tomllib
from collections.abc import Iterable
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..core.errors import UsageError

__all__ = ["Catalog", "catalogs", "use_catalogs", "catalogs_in_use", "user_catalog_paths", "load_config",
           "dataset_entry", "entry_catalog", "catalog_entries", "configured_data_root", "config_path", "builtin_path",
           "resolve_entry_path"]

CONFIG_ENV = "IMUBENCH_DATASETS_TOML"
CATALOG_ENV = "IMUBENCH_CATALOG"
LOCAL_CATALOG = "imubench.toml"
_PACKAGE_ROOT = Path(__file__).resolve().parents[1]
#: the catalogue shipped as package data (a symlink to the top-level datasets.toml in a checkout)
BUILTIN = _PACKAGE_ROOT / "datasets.toml"

#: the catalogues of ``--catalog`` (set by the CLI, and in workers from the run's context)
_EXTRA: list[Path] = []


@dataclass(frozen=True)
class Catalog:
    """One catalogue file: where it is, how it was named (``origin``), and its parsed content."""

    path: Path
    origin: str
    data: dict[str, Any]
    #: the first layer (the shipped catalogue or its ``$IMUBENCH_DATASETS_TOML`` replacement):
    #: its ``path``s are sub-folders of the data root
    builtin: bool = False

    @property
    def label(self) -> str:
        """How ``imubench datasets list`` names it: ``built-in``, or the origin and the file."""
        return self.origin if self.origin == "built-in" else f"{self.origin} {self.path}"


def builtin_path() -> Path:
    """``$IMUBENCH_DATASETS_TOML`` if set, else the catalogue shipped inside the package."""
    env = os.environ.get(CONFIG_ENV)
    return Path(env).expanduser() if env else BUILTIN


config_path = builtin_path  # the name older code and tests use


def use_catalogs(paths: Iterable[str | os.PathLike]) -> None:
    """Make ``paths`` the ``--catalog`` files of this process (replacing earlier ones); each must exist."""
    files = []
    for p in paths:
        path = Path(p).expanduser().resolve()
        if not path.is_file():
            raise UsageError(f"--catalog {p}: file not found")
        files.append(path)
    _EXTRA[:] = files


@contextmanager
def catalogs_in_use(paths: Iterable[str | os.PathLike]):
    """Add ``paths`` after the ``--catalog`` files for the duration of a block (a run's recorded
    catalogues, in the planner and in its workers)."""
    before = list(_EXTRA)
    use_catalogs([*before, *paths])
    try:
        yield
    finally:
        _EXTRA[:] = before


def _sources() -> list[tuple[str, Path]]:
    """``[(origin, file)]`` in reading order; the first is the built-in layer when present."""
    out: list[tuple[str, Path]] = []
    env_builtin = os.environ.get(CONFIG_ENV)
    builtin = builtin_path()
    if env_builtin and not builtin.is_file():
        raise UsageError(f"${CONFIG_ENV}={env_builtin}: file not found")
    if builtin.is_file():
        out.append(("built-in" if not env_builtin else f"${CONFIG_ENV}", builtin))
    for item in os.environ.get(CATALOG_ENV, "").split(os.pathsep):
        if item.strip():
            path = Path(item.strip()).expanduser()
            if not path.is_file():
                raise UsageError(f"${CATALOG_ENV}: catalogue file not found: {item.strip()}")
            out.append((f"${CATALOG_ENV}", path))
    local = Path.cwd() / LOCAL_CATALOG
    if local.is_file():
        out.append((f"./{LOCAL_CATALOG}", local))
    out.extend(("--catalog", p) for p in _EXTRA)
    return out


@lru_cache(maxsize=32)
def _read(path: str, mtime_ns: int = 0) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{path}: invalid TOML: {exc}") from exc
    except OSError as exc:
        raise UsageError(f"{path}: cannot read catalogue: {exc}") from exc
    datasets = data.get("datasets", {})
    if not isinstance(datasets, dict) or not all(isinstance(v, dict) for v in datasets.values()):
        raise UsageError(f"{path}: [datasets] must hold one [datasets.NAME] table per dataset")
    return data


def catalogs() -> list[Catalog]:
    """The catalogues in force, first to last (a file named twice, by any path or link, is read
    once, at its first place). One ``stat`` per file and call: the file's identity (device,
    inode) finds repeats and its modification time keys the parsed contents (called per job)."""
    out, seen = [], set()
    for origin, path in _sources():
        st = os.stat(path)
        if (st.st_dev, st.st_ino) in seen:
            continue
        seen.add((st.st_dev, st.st_ino))
        first = origin in ("built-in", f"${CONFIG_ENV}")
        out.append(Catalog(path, origin, _read(str(path), st.st_mtime_ns), builtin=first))
    return out


def user_catalog_paths() -> list[str]:
    """The files of every catalogue but the built-in one, absolute (a run records them)."""
    return [str(c.path.resolve()) for c in catalogs() if not c.builtin]


def catalog_entries() -> dict[str, tuple[dict[str, Any], Catalog, list[Catalog]]]:
    """``{name: (entry, the catalogue it comes from, the earlier catalogues it overrides)}``."""
    out: dict[str, tuple[dict[str, Any], Catalog, list[Catalog]]] = {}
    for cat in catalogs():
        for name, entry in cat.data.get("datasets", {}).items():
            key = name.strip().lower()
            overridden = out[key][2] + [out[key][1]] if key in out else []
            out[key] = (entry, cat, overridden)
    return out


def load_config() -> dict[str, Any]:
    """The merged catalogue: ``{"settings": {...}, "datasets": {name: entry}}``."""
    settings: dict[str, Any] = {}
    for cat in catalogs():
        settings.update(cat.data.get("settings", {}))
    return {"settings": settings, "datasets": {k: v[0] for k, v in catalog_entries().items()}}


def dataset_entry(name: str) -> dict[str, Any]:
    """The ``[datasets.NAME]`` table in force (empty when no catalogue has one)."""
    hit = catalog_entries().get(name.strip().lower())
    return hit[0] if hit else {}


def entry_catalog(name: str) -> Catalog | None:
    """The catalogue the entry of ``name`` comes from (None when no catalogue has one)."""
    hit = catalog_entries().get(name.strip().lower())
    return hit[1] if hit else None


def resolve_entry_path(name: str) -> Path | None:
    """A dataset's folder when its catalogue fixes it: the ``path`` of an entry outside the
    built-in catalogue, relative to that catalogue's folder; None otherwise (the folder is then
    ``<data root>/<path or name>``)."""
    cat = entry_catalog(name)
    path = dataset_entry(name).get("path")
    if cat is None or cat.builtin or path is None:
        return None
    p = Path(os.path.expanduser(str(path)))
    return (p if p.is_absolute() else cat.path.resolve().parent / p).resolve()


def configured_data_root() -> Path | None:
    """``[settings] data_root`` of the last catalogue that sets it, relative to that file; None
    when unset. The built-in catalogue's is used only in a source checkout (where the packaged
    file is a symlink to the repository's): an installed package has no data folder of its own."""
    root, where = None, None
    for cat in catalogs():
        value = cat.data.get("settings", {}).get("data_root")
        if value:
            root, where = value, cat
    if not root or where is None:
        return None
    base = where.path.resolve().parent
    if where.builtin and base == _PACKAGE_ROOT:
        return None
    p = Path(os.path.expanduser(root))
    return (p if p.is_absolute() else base / p).resolve()
