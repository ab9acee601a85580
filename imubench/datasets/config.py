"""``datasets.toml``: the dataset catalogue (citation, licence, sources, splits) and the data root."""
from __future__ import annotations

import os
import tomllib
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..core.errors import UsageError

CONFIG_ENV = "IMUBENCH_DATASETS_TOML"
_PACKAGE_DIR = Path(__file__).resolve().parent


def config_path() -> Path | None:
    """``$IMUBENCH_DATASETS_TOML``, else the repository's ``datasets.toml``, else the packaged copy."""
    env = os.environ.get(CONFIG_ENV)
    if env:
        return Path(env)
    for cand in (_PACKAGE_DIR.parents[1] / "datasets.toml", _PACKAGE_DIR / "datasets.toml"):
        if cand.is_file():
            return cand
    return None


@lru_cache(maxsize=8)
def _read(path: str) -> dict[str, Any]:
    with open(path, "rb") as fh:
        try:
            return tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise UsageError(f"{path}: invalid TOML: {exc}") from exc


def load_config() -> dict[str, Any]:
    """The parsed catalogue (empty when there is none)."""
    path = config_path()
    return _read(str(path)) if path else {}


def dataset_entry(name: str) -> dict[str, Any]:
    """The ``[datasets.NAME]`` table (empty when absent)."""
    return load_config().get("datasets", {}).get(name, {})


def configured_data_root() -> Path | None:
    """``[settings] data_root`` of datasets.toml, relative to that file; None when unset."""
    path = config_path()
    root = load_config().get("settings", {}).get("data_root")
    if not root or path is None:
        return None
    p = Path(os.path.expanduser(root))
    return (p if p.is_absolute() else path.parent / p).resolve()
