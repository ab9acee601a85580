"""A name -> class registry with lazy ``"module:Class"`` targets and entry-point plugins.

Shared by the estimator and dataset registries. Names are canonical (lower-case). Every
registration records its source (the defining module, or the distribution whose entry point
named it). The same class under one name twice (a decorated class that its package's entry
point also names) is one entry; two different classes under one name are a
:class:`RegistryConflict`, raised when the name is used and shown by the listings, never a
silent drop. Unknown names raise :class:`~imubench.core.names.UnknownNameError` listing the
valid ones; a plugin is checked against the base class when it is first used.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Generic, TypeVar

from .errors import UsageError
from .names import UnknownNameError, canonical_name
from .plugins import env_plugins, load_plugins

T = TypeVar("T", bound=type)

__all__ = ["Registry", "RegistryConflict", "class_target"]


class RegistryConflict(UsageError):
    """Two different classes are registered under one name."""


def class_target(cls: type) -> str:
    """``"module:Qualname"``: how an entry point (or a lazy registration) names ``cls``."""
    return f"{cls.__module__}:{cls.__qualname__}"


def _module_source(target: str) -> str:
    return f"module {target.partition(':')[0]} ({target})"


class Registry(Generic[T]):
    """Registered classes of one kind (``kind`` names it in messages).

    ``entries``: name -> class or lazy ``"module:Class"`` target (the first registration);
    ``sources``: name -> where that came from; further different registrations of a name wait
    in ``_others`` until :meth:`get` resolves them (same class: merged; else a conflict).
    """

    def __init__(self, kind: str, base: type, entry_point_group: str, builtin_module: str):
        self.kind, self.base, self.group, self.builtin_module = kind, base, entry_point_group, builtin_module
        self.entries: dict[str, type | str] = {}
        self.sources: dict[str, str] = {}
        self._others: dict[str, list[tuple[type | str, str]]] = {}
        self._plugins_loaded = False

    # -- registering ----------------------------------------------------------------------
    def _add(self, key: str, obj: type | str, source: str) -> None:
        if key not in self.entries:
            self.entries[key], self.sources[key] = obj, source
            return
        candidates = [(self.entries[key], self.sources[key]), *self._others.get(key, [])]
        target = class_target(obj) if isinstance(obj, type) else obj
        for i, (have, have_source) in enumerate(candidates):
            if have is obj:
                return                                   # the same class again: a no-op
            if (class_target(have) if isinstance(have, type) else have) == target:
                if isinstance(obj, type):                # a lazy target met its class: keep the class
                    self._replace(key, i, obj, have_source)
                return
        self._others.setdefault(key, []).append((obj, source))

    def _replace(self, key: str, index: int, obj: type | str, source: str) -> None:
        if index == 0:
            self.entries[key], self.sources[key] = obj, source
        else:
            self._others[key][index - 1] = (obj, source)

    def register(self, name: str, target: str | None = None) -> Callable[[T], T] | None:
        """Decorator ``@registry.register("name")``, or a lazy ``"module:Class"`` target."""
        key = canonical_name(name)
        if target is not None:
            self._add(key, target, _module_source(target))
            return None

        def deco(cls: T) -> T:
            cls.name = key
            self._add(key, cls, _module_source(class_target(cls)))
            return cls

        return deco

    def unregister(self, name: str) -> None:
        key = canonical_name(name)
        self.entries.pop(key, None)
        self.sources.pop(key, None)
        self._others.pop(key, None)

    def _load_plugins(self) -> None:
        if self._plugins_loaded:
            return
        self._plugins_loaded = True
        importlib.import_module(self.builtin_module)  # registers the built-in classes
        for ep in entry_points(group=self.group):
            dist = getattr(ep, "dist", None)
            who = f"distribution {dist.name} {dist.version}" if dist is not None else "an entry point"
            self._add(canonical_name(ep.name), ep.value, f"{who} (entry point {ep.name} = {ep.value})")
        load_plugins(env_plugins())  # $IMUBENCH_PLUGINS: also in every worker process

    # -- looking up -----------------------------------------------------------------------
    def names(self) -> list[str]:
        """All registered names, sorted (conflicting ones included: :meth:`get` explains them)."""
        self._load_plugins()
        return sorted(self.entries)

    def builtin_names(self) -> list[str]:
        """Names registered by imubench itself (its own modules), sorted."""
        self._load_plugins()
        root = self.builtin_module.partition(".")[0] + "."
        return sorted(k for k, src in self.sources.items()
                      if src.startswith(f"module {root}") and not self._others.get(k))

    def _resolve(self, key: str, obj: type | str) -> type:
        if not isinstance(obj, str):
            return obj
        module, _, attr = obj.partition(":")
        cls = importlib.import_module(module)
        for part in attr.split("."):
            cls = getattr(cls, part)
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise TypeError(f"{self.kind} plugin '{key}' -> {obj} is not an imubench {self.base.__name__} subclass")
        return cls

    def get(self, name: str) -> T:
        """The class registered under ``name`` (imports a lazy target on first use).

        Raises :class:`RegistryConflict` naming every source when different classes claim it."""
        self._load_plugins()
        key = canonical_name(name)
        if key not in self.entries:
            raise UnknownNameError(self.kind, name, sorted(self.entries))
        cls = self._resolve(key, self.entries[key])
        self.entries[key] = cls
        others = self._others.pop(key, [])
        distinct = [(cls, self.sources[key])]
        for obj, source in others:
            other = self._resolve(key, obj)
            if all(other is not c for c, _ in distinct):
                distinct.append((other, source))
        if len(distinct) > 1:
            self._others[key] = [(c, s) for c, s in distinct[1:]]
            raise RegistryConflict(
                f"{self.kind} name '{key}' is registered by {len(distinct)} different classes: "
                + "; ".join(f"{class_target(c)} from {s}" for c, s in distinct)
                + ". Uninstall or rename one of them")
        if not cls.name:
            cls.name = key
        return cls
