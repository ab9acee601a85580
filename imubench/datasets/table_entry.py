"""``imubench datasets add``: a ``table`` entry built from command-line specs (``X,Y,Z:UNIT``) and
appended to ``./imubench.toml`` once it loads."""
from __future__ import annotations

import glob
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.errors import UsageError
from .base import REGISTRY, get_dataset
from .config import LOCAL_CATALOG, catalogs_in_use

__all__ = ["TableEntry", "table_options", "add_table_entry", "entry_toml"]

NAME_RE = re.compile(r"[a-z0-9][a-z0-9_-]*")


@dataclass(frozen=True)
class TableEntry:
    """What ``add`` wrote: the dataset's name, the catalogue file, the TOML text, the trials found."""

    name: str
    path: Path
    text: str
    trials: list[str]


def _columns_unit(option: str, spec: str) -> dict[str, Any]:
    """``"ax,ay,az:g"`` -> ``{"columns": ["ax", "ay", "az"], "unit": "g"}``."""
    cols, sep, unit = spec.rpartition(":")
    names = [c.strip() for c in cols.split(",") if c.strip()]
    if not sep or not unit.strip() or len(names) not in (1, 3):
        raise UsageError(f"--{option} {spec!r}: expected X,Y,Z:UNIT (three columns, or one (N, 3) array, and a unit)")
    return {"columns": names, "unit": unit.strip()}


def _quat(spec: str) -> dict[str, Any]:
    """``"qx,qy,qz,qw:xyzw:sensor_to_earth:ENU"`` -> the ``quat`` table (omitted parts: the defaults)."""
    parts = spec.split(":")
    names = [c.strip() for c in parts[0].split(",") if c.strip()]
    if len(names) not in (1, 4) or len(parts) > 4:
        raise UsageError(f"--quat {spec!r}: expected A,B,C,D:ORDER:DIRECTION:FRAME")
    out: dict[str, Any] = {"columns": names}
    for key, value in zip(("order", "direction", "frame"), parts[1:], strict=False):
        if value.strip():
            out[key] = value.strip()
    return out


def table_options(files: str, *, time: str | None = None, fs: float | None = None, acc: str, gyr: str,
                  mag: str | None = None, quat: str | None = None, mask: str | None = None, fmt: str | None = None,
                  delimiter: str | None = None, axes: str | None = None, fill: str = "error") -> tuple[str, dict]:
    """The entry's ``path`` (the glob's folder part) and ``options`` from the command-line specs."""
    parts = Path(files).parts
    k = next((i for i, p in enumerate(parts) if glob.has_magic(p)), len(parts) - 1)
    folder = Path(*parts[:k]) if k else Path(".")
    opts: dict[str, Any] = {"files": Path(*parts[k:]).as_posix()}
    if fmt:
        opts["format"] = fmt
    if delimiter:
        opts["delimiter"] = delimiter
    if time is not None:
        col, sep, unit = time.rpartition(":")
        if not sep or not col.strip() or not unit.strip():
            raise UsageError(f"--time {time!r}: expected COLUMN:UNIT, e.g. t:ms")
        opts["time"] = {"column": col.strip(), "unit": unit.strip()}
    else:
        opts["fs"] = float(fs)
    opts["acc"] = _columns_unit("acc", acc)
    opts["gyr"] = _columns_unit("gyr", gyr)
    if mag:
        opts["mag"] = _columns_unit("mag", mag)
    if quat:
        opts["quat"] = _quat(quat)
    if mask:
        opts["mask"] = {"column": mask}
    if axes:
        opts["axes"] = [a.strip() for a in axes.split(",")]
    if fill != "error":
        opts["fill"] = fill
    return folder.as_posix(), opts


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {v!r}")


def entry_toml(name: str, path: str, options: dict[str, Any]) -> str:
    """The ``[datasets.NAME]`` and ``[datasets.NAME.options]`` tables as TOML text."""
    lines = [f"[datasets.{name}]", 'adapter = "table"', f"path = {_toml_value(path)}", "",
             f"[datasets.{name}.options]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in options.items()]
    return "\n".join(lines) + "\n"


def add_table_entry(name: str, files: str, **specs: Any) -> TableEntry:
    """Append a ``table`` entry for ``files`` to ``./imubench.toml`` after checking that its options
    are valid and that it finds at least one trial; the file is left untouched otherwise."""
    key = name.strip().lower()
    if not NAME_RE.fullmatch(key):
        raise UsageError(f"dataset name {name!r}: use lower-case letters, digits, '_' and '-'")
    if key in REGISTRY.names():
        raise UsageError(f"'{key}' is an imubench dataset or adapter; choose another name")
    target = Path.cwd() / LOCAL_CATALOG
    old = target.read_text(encoding="utf-8") if target.is_file() else ""
    if re.search(rf"^\s*\[datasets\.{re.escape(key)}\]", old, flags=re.M):
        raise UsageError(f"{target} already has [datasets.{key}]: edit it there, or remove it first")
    if not any(Path(p).is_file() for p in glob.glob(files, recursive=True)):
        raise UsageError(f"--files {files!r}: no file matches (from {Path.cwd()})")
    path, options = table_options(files, **specs)
    text = entry_toml(key, path, options)
    new = (old.rstrip("\n") + "\n\n" if old.strip() else "") + text
    trial_file = target.with_name(f".{LOCAL_CATALOG}.{os.getpid()}.tmp")
    trial_file.write_text(new, encoding="utf-8")
    try:
        with catalogs_in_use([trial_file]):
            trials = get_dataset(key).trial_names()
    finally:
        trial_file.unlink()
    target.write_text(new, encoding="utf-8")
    return TableEntry(key, target, text, trials)
