"""The estimator contract and the estimator registry.

An estimator turns a trial's sensor data into attitude: ``estimate(trial) -> (N, 4)`` float64
unit quaternions ``w, x, y, z``, rotation sensor -> earth (ENU; a 6D estimator's heading is
arbitrary). As in scikit-learn, ``__init__`` only stores the parameters named in its signature
(``get_params`` reads them back, so every result records its configuration); the work happens
in ``_estimate(sensors)``, which sees :class:`~imubench.core.trial.Sensors` and never the
reference. Capabilities are declared as :class:`EstimatorTags`; runner and report branch on
tags, never on class names. Tags belong to the instance (as scikit-learn's ``__sklearn_tags__``):
``Cls.tags`` is the class's declaration, ``est.tags`` is ``est.get_tags()``, which an estimator
overrides when what it loads changes them (a checkpoint's window sets a network's look-ahead).
"""
from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np

from ..core.errors import UsageError
from ..core.names import UnknownNameError, canonical_name
from ..core.registry import Registry
from ..core.trial import Sensors, Trial

__all__ = [
    "Estimator", "EstimatorTags", "EstimatorInputError", "UnknownNameError", "Param",
    "register_estimator", "get_estimator", "estimator_class", "list_estimators", "canonical_name",
]


class _Misfit(Exception):
    """A value that does not fit its :class:`Param` (:meth:`Param.coerce` adds the message)."""


@functools.cache
def _init_defaults(cls: type, init: Callable[..., None]) -> tuple[tuple[str, Any], ...]:
    """``(name, default)`` of ``init``'s parameters; ``inspect.signature`` costs ~0.15 ms, and
    estimate() reads the parameters twice per call (keyed by ``init`` too, so a class whose
    ``__init__`` is replaced is read again)."""
    sig = inspect.signature(init)
    return tuple((k, p.default) for k, p in sig.parameters.items()
                 if k != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))


class EstimatorInputError(UsageError):
    """The trial lacks what the estimator needs (e.g. a 9D filter on a trial without magnetometer)."""


@dataclass(frozen=True)
class EstimatorTags:
    """What an estimator is and can do.

    family: ``"classical"`` or ``"learned"`` (or ``"baseline"`` for the floors).
    uses_mag: reads the magnetometer (9D). estimates_heading: its heading means something
    (9D filters); 6D filters and yaw-free networks do not. causal: uses no future samples;
    lookahead_samples: how many future samples one output needs (0 when causal).
    lookahead_seconds: a look-ahead fixed in time instead, s (a network fed at a fixed input rate
    whatever the trial's rate); :meth:`lookahead_for` turns either into samples of a trial.
    trainable: has a ``fit``/training path.
    """

    family: str = "classical"
    uses_mag: bool = False
    estimates_heading: bool = False
    causal: bool = True
    lookahead_samples: int = 0
    lookahead_seconds: float = 0.0
    trainable: bool = False

    def lookahead_for(self, fs: float) -> int:
        """Future samples one output needs on a trial sampled at ``fs`` Hz."""
        return max(self.lookahead_samples, math.ceil(self.lookahead_seconds * float(fs) - 1e-9))

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class _TagsAttribute:
    """The ``tags`` attribute: on the class, the declared defaults; on an instance, ``get_tags()``."""

    def __init__(self, default: EstimatorTags):
        self.default = default

    def __get__(self, obj: Any, owner: type | None = None) -> EstimatorTags:
        return self.default if obj is None else obj.get_tags()

    def __set__(self, obj: Any, value: Any) -> None:
        raise AttributeError(f"{type(obj).__name__}.tags is read-only on an instance: declare the class's "
                             "tags, override get_tags() for tags that depend on the instance")


_KINDS = ("float", "int", "bool", "str", "quat")
_TRUE, _FALSE = ("true", "yes", "on"), ("false", "no", "off")


@dataclass(frozen=True)
class Param:
    """The declared type and range of one estimator parameter (read by validation, help and tune).

    kind: ``"float"``, ``"int"``, ``"bool"``, ``"str"`` or ``"quat"`` (4 finite numbers
    ``w, x, y, z``, not all zero). low/high: inclusive bounds of a number (``low_open``/
    ``high_open`` exclude them). choices: the allowed values of a string (for a quaternion: the
    names of states it may also take, e.g. ``"broad"``). none_ok: ``None``
    is allowed too (meaning given in ``param_help``).
    """

    kind: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    none_ok: bool = False

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"Param kind must be one of {', '.join(_KINDS)}, got {self.kind!r}")

    def describe(self) -> str:
        """``"float > 0"``, ``"int in [1, 100]"``, ``"one of 'numba', 'filterpy'"``, … (for messages and help)."""
        if self.kind == "quat":
            text = "4 numbers w,x,y,z" + "".join(f" or {c!r}" for c in self.choices)
        elif self.choices:
            text = "one of " + ", ".join(map(repr, self.choices))
        else:
            text = self.kind
            lo = None if self.low is None else f"{'>' if self.low_open else '>='} {self.low:g}"
            hi = None if self.high is None else f"{'<' if self.high_open else '<='} {self.high:g}"
            if lo and hi and not self.low_open and not self.high_open:
                text += f" in [{self.low:g}, {self.high:g}]"
            elif lo or hi:
                text += " " + " and ".join(x for x in (lo, hi) if x)
        return text + (" or None" if self.none_ok else "")

    def coerce(self, value: Any) -> Any:
        """The value in its canonical form (int -> float for a float, a list -> tuple of floats for a
        quaternion); raises ``ValueError`` with the expected type and range if it does not fit."""
        try:
            return self._canonical(value)
        except _Misfit:
            raise ValueError(f"expected {self.describe()}, got {value!r}") from None

    def _canonical(self, value: Any) -> Any:
        """:meth:`coerce` without its message (built only for a misfit: estimate() checks every
        parameter on every call)."""
        if value is None and self.none_ok:
            return None
        bad = _Misfit
        if self.kind == "bool":
            if isinstance(value, (bool, np.bool_)):
                return bool(value)
            if isinstance(value, int) and value in (0, 1):
                return bool(value)
            word = value.strip().lower() if isinstance(value, str) else None
            if word in _TRUE or word in _FALSE:
                return word in _TRUE
            raise bad
        if self.kind == "str":
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise bad
            return value
        if self.kind == "quat":
            if isinstance(value, str) and value.strip().lower() in self.choices:
                return value.strip().lower()              # a named state (e.g. q0="broad")
            if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 4:
                raise bad
            if not all(isinstance(x, (int, float, np.number)) and not isinstance(x, bool) for x in value):
                raise bad
            q = tuple(float(x) for x in value)
            if not all(math.isfinite(x) for x in q) or not any(q):
                raise bad
            return q
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
            raise bad
        if self.kind == "int":
            if not float(value).is_integer():
                raise bad
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise bad
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            raise bad
        if self.high is not None and (value > self.high or (self.high_open and value == self.high)):
            raise bad
        return value


class Estimator:
    """Base class of every estimator. Subclasses set ``name``, ``tags``, ``param_help`` and
    implement ``_estimate``; parameters are the keyword arguments of ``__init__``."""

    name: ClassVar[str] = ""
    #: the class's declared tags (``Cls.tags``); ``est.tags`` on an instance is ``est.get_tags()``
    tags: ClassVar[EstimatorTags] = _TagsAttribute(EstimatorTags())  # type: ignore[assignment]
    #: one line per parameter: meaning and unit
    param_help: ClassVar[dict[str, str]] = {}
    #: the type and range of each parameter, checked before any job runs
    param_spec: ClassVar[dict[str, Param]] = {}
    #: how default parameters were chosen (shown in reports)
    tuning: ClassVar[str] = "library defaults"
    #: distributions whose version can change the estimate (beyond numpy and numba, which every
    #: job uses): part of the result cache's key
    packages: ClassVar[tuple[str, ...]] = ()
    #: whether :meth:`estimate_grid` may run on several trials at once in threads of one process
    #: (a grid search does so to use every core): true only where its work releases the GIL and
    #: shares no state between calls (imubench's compiled filters)
    grid_threads_safe: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        declared = cls.__dict__.get("tags")
        if isinstance(declared, EstimatorTags):
            cls.tags = _TagsAttribute(declared)  # type: ignore[assignment]

    # -- tags ---------------------------------------------------------------------------
    def get_tags(self) -> EstimatorTags:
        """This instance's tags: the class's declaration unless what the instance loads changes
        them (override then; may load a checkpoint). Runner, checks and report read these."""
        return type(self).tags

    # -- parameters -------------------------------------------------------------------
    @classmethod
    def param_defaults(cls) -> dict[str, Any]:
        """The ``__init__`` parameters and their defaults (read once per class and ``__init__``)."""
        return dict(_init_defaults(cls, cls.__init__))

    @classmethod
    def check_param_names(cls, names: Any, label: str | None = None) -> None:
        """Raise ``ValueError`` naming every entry of ``names`` that is not an ``__init__`` parameter."""
        valid = cls.param_defaults()
        unknown = sorted(set(names) - set(valid))
        if unknown:
            what = "parameter" if len(unknown) == 1 else "parameters"
            raise UsageError(f"estimator '{label or cls.name}' has no {what} {', '.join(map(repr, unknown))}; "
                             f"parameters: {', '.join(valid) or 'none'}")

    @classmethod
    def check_param_values(cls, params: Mapping[str, Any]) -> tuple[dict[str, Any], list[str]]:
        """Coerce ``params`` through ``param_spec``: (the canonical values, one message per bad value).

        An undeclared parameter (an estimator from a plugin without ``param_spec``) passes as given,
        a list made a tuple so the setting stays hashable.
        """
        out, problems = {}, []
        for k, v in params.items():
            spec = cls.param_spec.get(k)
            if spec is None:
                out[k] = tuple(v) if isinstance(v, list) else v
                continue
            try:
                out[k] = spec.coerce(v)
            except ValueError as exc:
                problems.append(f"{k}: {exc}")
        return out, problems

    def _check_values(self, params: Mapping[str, Any]) -> None:
        """Raise ``ValueError`` naming every value of ``params`` outside its ``param_spec`` (so native
        code, which may abort the process on a bad value, never sees one)."""
        _, problems = self.check_param_values(params)
        if problems:
            raise ValueError(f"estimator '{self.name}': " + "; ".join(problems))

    def get_params(self) -> dict[str, Any]:
        """Current parameters (the ``__init__`` arguments), JSON-friendly."""
        return {k: getattr(self, k) for k in self.param_defaults()}

    def set_params(self, **params: Any) -> Estimator:
        self.check_param_names(params, self.name)
        for k, v in params.items():
            setattr(self, k, v)
        return self

    def clone(self, **params: Any) -> Estimator:
        """A fresh estimator with the same parameters, some changed."""
        p = self.get_params()
        p.update(params)
        return type(self)(**p)

    # -- work -------------------------------------------------------------------------
    def estimate(self, trial: Trial) -> np.ndarray:
        """Attitude for every sample: (N, 4) float64 ``w, x, y, z``, sensor -> earth (ENU)."""
        self._check_values(self.get_params())
        sensors = trial.sensors()
        if self.tags.uses_mag and sensors.mag is None:
            raise EstimatorInputError(f"estimator '{self.name}' needs a magnetometer, trial {trial.key} has none")
        q = np.asarray(self._estimate(sensors), dtype=np.float64)
        if q.shape != (trial.n, 4):
            raise RuntimeError(f"estimator '{self.name}' returned shape {q.shape} for {trial.key}, "
                               f"expected ({trial.n}, 4)")
        return q

    def _estimate(self, sensors: Sensors) -> np.ndarray:
        raise NotImplementedError

    def estimate_grid(self, trials: Sequence[Trial], settings: Sequence[Mapping[str, Any]]) -> list[np.ndarray]:
        """Estimates for several trials under several parameter settings at once (grid searches).

        ``settings``: parameter changes relative to this estimator's parameters (``[{}]``: as
        is). Returns one (P, N_i, 4) array per trial, P = ``len(settings)``, where row ``p``
        equals ``self.clone(**settings[p]).estimate(trial)``. Compiled filters override
        ``_estimate_grid(sensors_list, params_list)`` to run everything in one call.
        """
        params = []
        for change in settings:
            self.check_param_names(change, self.name)
            params.append({**self.get_params(), **change})
            self._check_values(params[-1])
        sensors = []
        for trial in trials:
            if self.tags.uses_mag and trial.mag is None:
                raise EstimatorInputError(f"estimator '{self.name}' needs a magnetometer, trial {trial.key} has none")
            sensors.append(trial.sensors())
        out = [np.asarray(q, dtype=np.float64) for q in self._estimate_grid(sensors, params)]
        for trial, q in zip(trials, out, strict=True):
            if q.shape != (len(params), trial.n, 4):
                raise RuntimeError(f"estimator '{self.name}' returned shape {q.shape} for {trial.key}, "
                                   f"expected ({len(params)}, {trial.n}, 4)")
        return out

    def _estimate_grid(self, sensors: Sequence[Sensors], params: Sequence[dict[str, Any]]) -> list[np.ndarray]:
        """Default: one clone per setting, one trial at a time."""
        clones = [type(self)(**p) for p in params]
        return [np.stack([c._estimate(s) for c in clones]) for s in sensors]

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


# -- registry -----------------------------------------------------------------------------
ENTRY_POINT_GROUP = "imubench.estimators"
REGISTRY: Registry[type[Estimator]] = Registry("estimator", Estimator, ENTRY_POINT_GROUP,
                                               "imubench.estimators.builtin")
_REGISTRY = REGISTRY.entries  # the name -> class (or lazy target) table


def register_estimator(name: str, target: str | None = None) -> Callable[[type[Estimator]], type[Estimator]] | None:
    """Register an estimator class under ``name``.

    As a decorator: ``@register_estimator("madgwick")``. Lazily: ``register_estimator("modela",
    "imubench.estimators.learned.models:ModelA")`` imports the module only when it is used.
    A duplicate name raises.
    """
    return REGISTRY.register(name, target)


def list_estimators() -> list[str]:
    """All registered estimator names, sorted."""
    return REGISTRY.names()


def estimator_class(name: str) -> type[Estimator]:
    """The class registered under ``name`` (imports lazy targets)."""
    return REGISTRY.get(name)


def get_estimator(name: str, **params: Any) -> Estimator:
    """An estimator instance: registered ``name`` and parameters (unknown parameters raise)."""
    cls = estimator_class(name)
    cls.check_param_names(params, canonical_name(name))
    est = cls(**params)
    est.name = canonical_name(name)
    return est
