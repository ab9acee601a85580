"""The catalogue-backed adapter: :class:`CatalogAdapter`, a
:class:`~imubench.datasets.base.DatasetAdapter` whose folder, splits and options come from
``datasets.toml``, and the paper's trial numbering (:meth:`CatalogAdapter.trial_number`,
:func:`leading_number`).
"""
from __future__ import annotations

import fnmatch
import hashlib
import os
import re
from collections.abc import Iterable
from functools import cached_property
from pathlib import Path
from typing import Any

from .base import DataNotFoundError, DatasetAdapter
from .config import dataset_entry, entry_catalog, resolve_entry_path

__all__ = ["CatalogAdapter", "leading_number"]


def leading_number(name: str) -> int | None:
    """``"02_undisturbed_slow_rotation_B"`` -> 2; None without a leading number."""
    m = re.match(r"(\d+)", name)
    return int(m.group(1)) if m else None


class CatalogAdapter(DatasetAdapter):
    """An adapter configured by its ``[datasets.NAME]`` table in ``datasets.toml``.

    ``path`` (sub-folder under the data root, default the name), ``options`` (adapter settings,
    overridable per instance: ``get_dataset("repoimu").with_options(align_body=False)``) and
    ``splits`` (lists of paper trial numbers, ints, or glob patterns, strings) come from there.
    Subclasses implement ``_index()`` ({trial name: files}) and ``load_trial``, and number their
    trials by :meth:`loader_key` or by overriding :meth:`trial_number`; the index is built once
    per instance.
    """

    default_options: dict[str, Any] = {}

    def __init__(self, data_root: str | os.PathLike | None = None, *, name: str | None = None, **options: Any):
        super().__init__(data_root, name=name)
        opts = dict(self.default_options)
        configured = dict(self.entry.get("options", {}))
        unknown = sorted(set(configured) - set(opts))
        if unknown:
            raise ValueError(f"{self.catalogue_file} [datasets.{self.name}.options]: unknown option(s) {unknown}; "
                             f"valid: {sorted(opts)}")
        opts.update(configured)
        bad = sorted(set(options) - set(opts))
        if bad:
            raise ValueError(f"dataset '{self.name}': unknown option(s) {bad}; valid: {sorted(opts)}")
        opts.update(options)
        self.options = opts

    def with_options(self, **options: Any) -> CatalogAdapter:
        """A new adapter on the same data root with some options changed."""
        return type(self)(self.data_root, name=self.name, **{**self.options, **options})

    def cache_state(self) -> dict:
        """The data root and options, the dataset's folder and its catalogue entry."""
        return {**super().cache_state(), "path": str(self.path), "entry": self.entry}

    @property
    def entry(self) -> dict[str, Any]:
        return dataset_entry(self.name)

    @property
    def catalogue_file(self) -> str:
        """The catalogue file the entry comes from (for messages)."""
        cat = entry_catalog(self.name)
        return str(cat.path) if cat else "datasets.toml"

    @property
    def path(self) -> Path:
        """The dataset's folder: the ``path`` of a user catalogue's entry (relative to that file),
        else ``<data root>/<path or name>``."""
        return resolve_entry_path(self.name) or super().path

    def subdir(self) -> str:
        return str(self.entry.get("path", self.name))

    # -- index ---------------------------------------------------------------------------------
    @cached_property
    def index(self) -> dict[str, Any]:
        root = self.path
        if not root.is_dir() and resolve_entry_path(self.name):
            raise DataNotFoundError(f"dataset '{self.name}': folder not found: {root} (path = "
                                    f"{self.entry['path']!r} in {self.catalogue_file})")
        if not root.is_dir():
            raise DataNotFoundError(
                f"dataset '{self.name}': folder not found: {root} (data root {self.data_root}); expected layout: "
                f"{self.entry.get('layout', 'see docs/datasets.md')}. Set --data-root / $IMUBENCH_DATA, or run "
                f"`imubench datasets fetch {self.name}`")
        return self._index()

    def _index(self) -> dict[str, Any]:
        raise NotImplementedError

    def trial_names(self) -> list[str]:
        return sorted(self.index, key=lambda n: (self.trial_number(n) or 10**9, n))

    def _lookup(self, name: str) -> Any:
        if name not in self.index:
            from ..core.names import UnknownNameError
            raise UnknownNameError(f"{self.name} trial", name, sorted(self.index))
        return self.index[name]

    def trial_files(self, name: str) -> list[Path]:
        files = self._lookup(name)
        return [Path(p) for p in (files if isinstance(files, (list, tuple)) else [files])]

    def fingerprint(self, name: str) -> str:
        """The files' content (:meth:`DatasetAdapter.fingerprint`) and the adapter's options,
        which change what is read from them; no code."""
        h = hashlib.sha256(super().fingerprint(name).encode())
        h.update(repr(sorted(self.options.items())).encode())
        return h.hexdigest()

    # -- numbering and splits ------------------------------------------------------------------
    def loader_key(self, name: str) -> str | None:
        """What the paper's data loader sorted this trial by (e.g. its relative path), None when
        the dataset's trials are not numbered by loader order (the default)."""
        return None

    def trial_number(self, name: str) -> int | None:
        """The paper's sequence number of a trial (Table 3): the 1-based position of its
        :meth:`loader_key` among all trials' keys; None for an unknown trial or without a key."""
        if name not in self.index or self.loader_key(name) is None:
            return None
        return sorted(self.loader_key(n) for n in self.index).index(self.loader_key(name)) + 1

    def splits(self) -> dict[str, list[str]]:
        """``[datasets.NAME.splits]``: each split a list of trial numbers (int) and/or globs (str),
        or the string ``"not OTHER"``: every trial not in split ``OTHER``."""
        names = self.trial_names()
        spec = dict(self.entry.get("splits", {}))
        out: dict[str, list[str]] = {}
        for split, members in spec.items():
            if isinstance(members, str):
                continue
            if not isinstance(members, list) or not all(isinstance(m, (int, str)) for m in members):
                raise ValueError(f"{self.catalogue_file} [datasets.{self.name}.splits] {split}: expected a list of "
                                 f"trial numbers and glob patterns, or \"not OTHER\"; got {members!r}")
            nums = {m for m in members if isinstance(m, int)}
            pats = [m for m in members if isinstance(m, str)]
            out[split] = [n for n in names if self.trial_number(n) in nums
                          or any(fnmatch.fnmatchcase(n, p) for p in pats)]
        for split, members in spec.items():
            if isinstance(members, str):
                m = re.fullmatch(r"not\s+(\S+)", members.strip())
                if not m or m.group(1) not in out:
                    raise ValueError(f"{self.catalogue_file} [datasets.{self.name}.splits] {split} = {members!r}: "
                                     f"expected \"not OTHER\" with OTHER one of {sorted(out)}")
                other = set(out[m.group(1)])
                out[split] = [n for n in names if n not in other]
        return out

    def base_meta(self, name: str, files: Iterable[Path]) -> dict[str, Any]:
        """Provenance common to all adapters: files (relative to the data root), options, number."""
        rel = []
        for p in files:
            try:
                rel.append(str(Path(p).relative_to(self.data_root)) if self.data_root else str(p))
            except ValueError:
                rel.append(str(p))
        return {"files": rel, "adapter_options": dict(self.options), "paper_number": self.trial_number(name)}
