"""The dataset-adapter contract, its two errors (:class:`DataNotFoundError`: files absent;
:class:`DatasetFormatError`: a file that cannot be turned into a trial) and the dataset registry.

An adapter turns one dataset, as its authors publish it, into :class:`~imubench.core.trial.Trial`
records. It lists trial names without loading them (``trial_names``) and loads one trial at a
time (``load_trial``), so a worker loads only what it needs. Real datasets live under a data
root: ``--data-root`` / ``data_root=``, else the ``IMUBENCH_DATA`` environment variable, else
the ``data_root`` setting of ``datasets.toml``; each dataset in the sub-folder named by its
``path`` setting (default: its name).
"""
from __future__ import annotations

import fnmatch
import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

from ..core.codehash import hash_memo
from ..core.names import UnknownNameError, canonical_name
from ..core.registry import Registry
from ..core.trial import Trial

__all__ = [
    "DatasetAdapter", "DataNotFoundError", "DatasetFormatError", "register_dataset", "get_dataset", "list_datasets",
    "load_dataset", "resolve_data_root", "parse_dataset_spec", "select_trials", "FINGERPRINT_SCHEME",
    "check_dataset_options",
]

ENTRY_POINT_GROUP = "imubench.datasets"
DATA_ENV = "IMUBENCH_DATA"
#: version of what a trial fingerprint hashes (2: data only, no adapter source); baselines record it
FINGERPRINT_SCHEME = 2


class DataNotFoundError(FileNotFoundError):
    """A dataset's files are not where the data root says; the message says where it looked."""


class DatasetFormatError(ValueError):
    """A dataset file is unreadable, incomplete or inconsistent; names file and field."""

    def __init__(self, path: str | os.PathLike, field: str, message: str):
        self.path, self.field = str(path), field
        super().__init__(f"{path}: field '{field}': {message}")


class DatasetAdapter:
    """Base class of dataset adapters. Subclasses set ``name`` and implement ``trial_names``
    and ``load_trial``; ``requires_data`` is False for generated datasets (synthetic)."""

    name: str = ""
    description: ClassVar[str] = ""
    requires_data: ClassVar[bool] = True
    #: a generic adapter (``table``) exists only through catalogue entries that name it
    catalogue_only: ClassVar[bool] = False

    def __init__(self, data_root: str | os.PathLike | None = None, *, name: str | None = None):
        if name:  # a catalogue entry using this adapter under its own name
            self.name = canonical_name(name)
        self.data_root = resolve_data_root(data_root) if self.requires_data else None

    # -- location -----------------------------------------------------------------------
    @property
    def path(self) -> Path:
        """The dataset's folder under the data root."""
        if self.data_root is None:
            raise DataNotFoundError(
                f"dataset '{self.name}': no data root set; pass --data-root DIR or set {DATA_ENV} "
                f"(or data_root in datasets.toml), or fetch it with `imubench datasets fetch {self.name}`")
        return self.data_root / self.subdir()

    def subdir(self) -> str:
        return self.name

    def is_present(self) -> bool:
        try:
            return (not self.requires_data) or self.path.is_dir()
        except DataNotFoundError:
            return False

    # -- content ------------------------------------------------------------------------
    def trial_names(self) -> list[str]:
        raise NotImplementedError

    def load_trial(self, name: str) -> Trial:
        raise NotImplementedError

    def trial_files(self, name: str) -> list[Path]:
        """The files a trial is read from (lets :meth:`fingerprint` skip loading); [] if unknown."""
        return []

    def index_files(self) -> list[Path]:
        """Files of the dataset (not of one trial) that :meth:`load_trial` reads, e.g. an index of
        descriptions and groups; part of the decoded-trial cache's key (:mod:`.trialcache`)."""
        return []

    def cache_state(self) -> dict:
        """What besides the files decides how this adapter decodes a trial (data root, options);
        part of the decoded-trial cache's key (:mod:`.trialcache`)."""
        return {"data_root": str(self.data_root), "options": getattr(self, "options", None)}

    def fingerprint(self, name: str) -> str:
        """Content hash of a trial's data (result cache, manifest, baselines): the dataset's name
        and the names and bytes of the files :meth:`trial_files` names, else the loaded trial's
        arrays. No code: the adapter's source belongs to the code version
        (:func:`imubench.runner.provenance.code_version`), so a changed fingerprint means
        changed data."""
        files = [Path(p) for p in self.trial_files(name)]
        if not files:
            return self.load_trial(name).fingerprint()
        scheme = f"{FINGERPRINT_SCHEME}|{self.name}"

        def compute() -> str:
            h = hashlib.sha256(scheme.encode())
            for path in files:
                h.update(path.name.encode())
                with open(path, "rb") as fh:
                    for chunk in iter(lambda: fh.read(1 << 20), b""):
                        h.update(chunk)
            return h.hexdigest()
        # the bytes are read again only when a file's stat changed (see core.codehash.HashMemo)
        return hash_memo().digest(f"trial:{scheme}", files, compute)

    def splits(self) -> dict[str, list[str]]:
        """Named subsets of trial names (e.g. the paper's ``train`` and ``test``)."""
        return {}

    def trials(self, split: str | None = None, pattern: str | None = None) -> list[str]:
        """Trial names in ``split`` (all when None) that match the glob ``pattern``."""
        names = self.trial_names()
        if split:
            splits = self.splits()
            if split not in splits:
                raise UnknownNameError(f"split of dataset '{self.name}'", split, sorted(splits),
                                       plural=f"splits of dataset '{self.name}'")
            wanted = set(splits[split])
            names = [n for n in names if n in wanted]
        return select_trials(names, pattern)

    def load(self, split: str | None = None, pattern: str | None = None) -> list[Trial]:
        """The trials of ``split`` matching ``pattern``, through the decoded-trial cache."""
        from .trialcache import cached_trial
        trials = [cached_trial(self, n) for n in self.trials(split, pattern)]
        hash_memo().save()  # the files' digests, once: the next process only stats the files
        return trials


def select_trials(names: list[str], pattern: str | None) -> list[str]:
    """Names matching a glob (comma-separated alternatives allowed); all when ``pattern`` is None."""
    if not pattern:
        return list(names)
    pats = [p.strip() for p in pattern.split(",") if p.strip()]
    return [n for n in names if any(fnmatch.fnmatchcase(n, p) for p in pats)]


def resolve_data_root(data_root: str | os.PathLike | None = None) -> Path | None:
    """The data root: argument, else ``$IMUBENCH_DATA``, else ``datasets.toml``'s ``data_root``."""
    if data_root:
        return Path(data_root).expanduser().resolve()
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env).expanduser().resolve()
    from .config import configured_data_root
    return configured_data_root()


# -- registry -----------------------------------------------------------------------------
REGISTRY: Registry[type[DatasetAdapter]] = Registry("dataset", DatasetAdapter, ENTRY_POINT_GROUP,
                                                    "imubench.datasets.builtin")


def register_dataset(name: str, target: str | None = None) -> Callable | None:
    """Register an adapter class (decorator) or a lazy ``"module:Class"`` target under ``name``."""
    return REGISTRY.register(name, target)


def list_datasets() -> list[str]:
    """Dataset names: the registered adapters (generic ones excepted) and every catalogue entry."""
    from .config import catalog_entries

    names = {n for n in REGISTRY.names() if not getattr(REGISTRY.entries[n], "catalogue_only", False)}
    return sorted(names | set(catalog_entries()))


def dataset_class(name: str) -> type[DatasetAdapter]:
    """The adapter class of a dataset: its catalogue entry's ``adapter`` (default: the name)."""
    from .config import dataset_entry, entry_catalog

    key = canonical_name(name)
    entry = dataset_entry(key)
    adapter = str(entry.get("adapter", key))
    if adapter != key and canonical_name(adapter) not in REGISTRY.names():
        raise UnknownNameError(f"dataset adapter (in {entry_catalog(key).path} [datasets.{key}])", adapter,
                               REGISTRY.names())
    if not entry and key not in REGISTRY.names():
        raise UnknownNameError("dataset", name, list_datasets())
    return REGISTRY.get(adapter)


def get_dataset(name: str, data_root: str | os.PathLike | None = None,
                options: dict | None = None) -> DatasetAdapter:
    """An adapter instance for a dataset name (registered, or an entry of a catalogue);
    ``options`` change some of its adapter options (``--dataset-option``,
    :func:`check_dataset_options`)."""
    from .config import dataset_entry

    cls = dataset_class(name)
    key = canonical_name(name)
    if cls.catalogue_only and not dataset_entry(key):
        raise UnknownNameError("dataset", name, list_datasets())
    adapter = cls(data_root=data_root) if key == cls.name else cls(data_root=data_root, name=key)
    if options:
        check_dataset_options(adapter, options)
        adapter = adapter.with_options(**options)
    return adapter


def _kind(value) -> str | None:
    """"bool", "number" or "string" (the option kinds a type check compares), else None."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    return "string" if isinstance(value, str) else None


def check_dataset_options(adapter: DatasetAdapter, options: dict) -> None:
    """Raise :class:`~imubench.core.errors.UsageError` naming the valid keys (with their current
    values) when ``options`` has a key the adapter does not know, or a value whose type differs
    from the key's current value's (a bool for a bool, a number for a number, a string for a string)."""
    from ..core.errors import UsageError

    have = getattr(adapter, "options", None)
    if not isinstance(have, dict) or not have or not hasattr(adapter, "with_options"):
        raise UsageError(f"dataset '{adapter.name}' has no options (given: {', '.join(sorted(options))})")
    valid = ", ".join(f"{k}={have[k]!r}" for k in sorted(have))
    unknown = sorted(set(options) - set(have))
    if unknown:
        raise UsageError(f"dataset '{adapter.name}': unknown option(s) {', '.join(unknown)}; valid options "
                         f"(current values): {valid}")
    bad = [f"{k}: expected a {_kind(have[k])} like {have[k]!r}, got {v!r}" for k, v in options.items()
           if _kind(have[k]) and _kind(v) != _kind(have[k])]
    if bad:
        raise UsageError(f"dataset '{adapter.name}': bad option value(s): {'; '.join(bad)}")


def parse_dataset_spec(spec: str) -> tuple[str, str | None]:
    """``"broad:test"`` -> ``("broad", "test")``; ``"synthetic"`` -> ``("synthetic", None)``."""
    name, _, split = spec.partition(":")
    return canonical_name(name), (split.strip() or None)


def load_dataset(spec: str, data_root: str | os.PathLike | None = None, trials: str | None = None,
                 options: dict | None = None) -> list[Trial]:
    """All trials of a dataset spec (``name`` or ``name:split``), optionally filtered by a glob,
    with some adapter ``options`` changed (see :func:`get_dataset`)."""
    name, split = parse_dataset_spec(spec)
    return get_dataset(name, data_root, options).load(split, trials)
