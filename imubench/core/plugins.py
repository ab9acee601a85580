"""Plugins: Python files or modules that register estimators or datasets when imported.

``--plugin FILE.py`` / ``--plugin package.module`` (repeatable) on the command line,
``$IMUBENCH_PLUGINS`` (os.pathsep-separated, read by the registries on first use), or
``imubench.run(plugins=[...])``. A file is imported under the module name
``imubench_plugin_<stem>``; importing one file or module twice is a no-op. A plugin that cannot
be imported raises :class:`PluginError` naming it and the exception (the CLI exits 2).
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import re
import sys
import traceback
from collections.abc import Iterable
from pathlib import Path

from .errors import UsageError

__all__ = ["ENV_VAR", "PluginError", "env_plugins", "plugin_specs", "load_plugin", "load_plugins"]

ENV_VAR = "IMUBENCH_PLUGINS"
_LOADED: dict[str, str] = {}   # resolved spec -> module name


class PluginError(UsageError):
    """A plugin file or module could not be imported."""


def env_plugins() -> list[str]:
    """The entries of ``$IMUBENCH_PLUGINS`` (empty ones skipped)."""
    return [p for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p.strip()]


def _is_file(spec: str) -> bool:
    return spec.endswith(".py") or os.sep in spec or (os.altsep or os.sep) in spec or Path(spec).is_file()


def _resolve(spec: str) -> str:
    """A file as its absolute path, a module as its dotted name."""
    spec = spec.strip()
    return str(Path(spec).expanduser().resolve()) if _is_file(spec) else spec


def plugin_specs(given: Iterable[str] = (), env: bool = True) -> list[str]:
    """``$IMUBENCH_PLUGINS`` (when ``env``) then ``given``, resolved, without repeats."""
    out: list[str] = []
    for spec in [*(env_plugins() if env else []), *given]:
        r = _resolve(spec)
        if r and r not in out:
            out.append(r)
    return out


def _module_name(path: Path) -> str:
    stem = re.sub(r"\W", "_", path.stem)
    name = f"imubench_plugin_{stem}"
    taken = sys.modules.get(name)
    if taken is not None and getattr(taken, "__file__", None) != str(path):
        name += "_" + hashlib.sha1(str(path).encode()).hexdigest()[:8]
    return name


def load_plugin(spec: str) -> str:
    """Import one plugin (a ``.py`` file or a dotted module name); returns its module name."""
    key = _resolve(spec)
    if key in _LOADED:
        return _LOADED[key]
    try:
        if _is_file(key):
            path = Path(key)
            if not path.is_file():
                raise PluginError(f"plugin {spec}: no such file")
            name = _module_name(path)
            module_spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module
            try:
                module_spec.loader.exec_module(module)
            except BaseException:
                sys.modules.pop(name, None)
                raise
        else:
            name = importlib.import_module(key).__name__
    except PluginError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure of the user's code is reported the same way
        where = ""
        here = str(Path(__file__).parent)
        frames = [f for f in traceback.extract_tb(exc.__traceback__)
                  if not f.filename.startswith((here, "<frozen"))]
        if frames:
            where = f" (at {frames[-1].filename}:{frames[-1].lineno})"
        raise PluginError(f"plugin {spec} failed to import: {type(exc).__name__}: {exc}{where}") from exc
    _LOADED[key] = name
    return name


def load_plugins(specs: Iterable[str]) -> list[str]:
    """Import every plugin in order; returns the resolved specs (what a manifest records)."""
    out = []
    for spec in specs:
        load_plugin(spec)
        out.append(_resolve(spec))
    return out
