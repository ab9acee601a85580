"""What ``imubench datasets list`` and ``info`` show: the registry joined with the catalogues
(:mod:`imubench.datasets.config`) and the local data (the CLI only formats these records)."""
from __future__ import annotations

import os
from typing import Any

import numpy as np

from .base import DataNotFoundError, get_dataset, list_datasets
from .config import catalog_entries, dataset_entry

__all__ = ["dataset_rows", "dataset_info", "trial_rows", "entry_origin"]


def entry_origin(name: str) -> str:
    """Where a dataset's entry comes from: ``built-in``, ``./imubench.toml /path/imubench.toml``, …
    plus the catalogues it overrides; ``registered (no catalogue entry)`` for an adapter alone."""
    hit = catalog_entries().get(name)
    if hit is None:
        return "registered (no catalogue entry)"
    _, cat, overridden = hit
    return cat.label + (f" (overrides {', '.join(c.label for c in overridden)})" if overridden else "")


def dataset_rows(data_root: str | os.PathLike | None = None) -> list[dict[str, Any]]:
    """One record per registered dataset: name, description, present locally, path, trial count."""
    rows = []
    for name in list_datasets():
        row: dict[str, Any] = {"name": name, "description": "", "present": False, "path": None, "trials": None,
                               "error": None, "catalog": entry_origin(name)}
        try:
            ad = get_dataset(name, data_root)
            row["description"] = dataset_entry(name).get("description") or ad.description
            row["present"] = ad.is_present()
            row["path"] = None if not ad.requires_data else str(ad.path)
            if row["present"]:
                row["trials"] = len(ad.trial_names())
        except DataNotFoundError as exc:
            row["error"] = str(exc)
        except (ValueError, OSError, KeyError) as exc:
            row["error"] = f"{type(exc).__name__}: {exc}"
        rows.append(row)
    return rows


def dataset_info(name: str, data_root: str | os.PathLike | None = None) -> dict[str, Any]:
    """Catalogue entry plus local state: citation, licence, homepage, source, layout, git blob ids,
    path, splits."""
    ad = get_dataset(name, data_root)
    e = dataset_entry(ad.name)
    info: dict[str, Any] = {k: e.get(k, "") for k in ("citation", "licence", "homepage", "source", "layout", "manual")}
    info.update(name=ad.name, description=e.get("description") or ad.description, downloads=e.get("downloads", []),
                catalogue=entry_origin(ad.name),
                git_blobs=e.get("git_blobs", {}),
                options=getattr(ad, "options", {}), present=ad.is_present(),
                path=str(ad.path) if ad.requires_data and ad.data_root is not None else None)
    info["splits"] = {k: len(v) for k, v in ad.splits().items()} if info["present"] else {}
    return info


def trial_rows(name: str, data_root: str | os.PathLike | None = None,
               pattern: str | None = None) -> list[dict[str, Any]]:
    """One record per trial (loaded): number, tags, samples, duration, rate, sensors, reference."""
    ad = get_dataset(name, data_root)
    split_of: dict[str, list[str]] = {}
    for split, members in ad.splits().items():
        for m in members:
            split_of.setdefault(m, []).append(split)
    rows = []
    for tname in ad.trials(None, pattern):
        row: dict[str, Any] = {"name": tname, "number": getattr(ad, "trial_number", lambda n: None)(tname),
                               "splits": split_of.get(tname, [])}
        try:
            tr = ad.load_trial(tname)
        except (ValueError, OSError, KeyError) as exc:
            row["error"] = f"{type(exc).__name__}: {exc}"
            rows.append(row)
            continue
        valid = np.all(np.isfinite(tr.quat_ref), axis=1)
        row.update(tags=list(tr.tags), n=tr.n, duration_s=tr.duration, fs=tr.fs, uniform=tr.uniform,
                   sensors="acc gyr" + (" mag" if tr.has_mag else ""), ref_coverage=float(valid.mean()),
                   ref_frame=tr.ref_frame, heading_valid=tr.heading_valid, eval_samples=int(tr.eval_mask.sum()))
        rows.append(row)
    return rows
