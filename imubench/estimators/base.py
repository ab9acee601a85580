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

import inspect
from dataclasses import asdict, dataclass
from typing import Any, Callable, ClassVar, Mapping, Sequence

import numpy as np

from ..core.errors import UsageError
from ..core.names import UnknownNameError, canonical_name
from ..core.registry import Registry
from ..core.trial import Sensors, Trial

__all__ = [
    "Estimator", "EstimatorTags", "EstimatorInputError", "UnknownNameError",
    "register_estimator", "get_estimator", "estimator_class", "list_estimators", "canonical_name",
]


class EstimatorInputError(UsageError):
    """The trial lacks what the estimator needs (e.g. a 9D filter on a trial without magnetometer)."""


@dataclass(frozen=True)
class EstimatorTags:
    """What an estimator is and can do.

    family: ``"classical"`` or ``"learned"`` (or ``"baseline"`` for the floors).
    uses_mag: reads the magnetometer (9D). estimates_heading: its heading means something
    (9D filters); 6D filters and yaw-free networks do not. causal: uses no future samples;
    lookahead_samples: how many future samples one output needs (0 when causal).
    trainable: has a ``fit``/training path.
    """

    family: str = "classical"
    uses_mag: bool = False
    estimates_heading: bool = False
    causal: bool = True
    lookahead_samples: int = 0
    trainable: bool = False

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


class Estimator:
    """Base class of every estimator. Subclasses set ``name``, ``tags``, ``param_help`` and
    implement ``_estimate``; parameters are the keyword arguments of ``__init__``."""

    name: ClassVar[str] = ""
    #: the class's declared tags (``Cls.tags``); ``est.tags`` on an instance is ``est.get_tags()``
    tags: ClassVar[EstimatorTags] = _TagsAttribute(EstimatorTags())  # type: ignore[assignment]
    #: one line per parameter: meaning and unit
    param_help: ClassVar[dict[str, str]] = {}
    #: how default parameters were chosen (shown in reports)
    tuning: ClassVar[str] = "library defaults"
    #: distributions whose version can change the estimate (beyond numpy and numba, which every
    #: job uses): part of the result cache's key
    packages: ClassVar[tuple[str, ...]] = ()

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
        sig = inspect.signature(cls.__init__)
        return {k: p.default for k, p in sig.parameters.items()
                if k != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}

    @classmethod
    def check_param_names(cls, names: Any, label: str | None = None) -> None:
        """Raise ``ValueError`` naming every entry of ``names`` that is not an ``__init__`` parameter."""
        valid = cls.param_defaults()
        unknown = sorted(set(names) - set(valid))
        if unknown:
            what = "parameter" if len(unknown) == 1 else "parameters"
            raise UsageError(f"estimator '{label or cls.name}' has no {what} {', '.join(map(repr, unknown))}; "
                             f"parameters: {', '.join(valid) or 'none'}")

    def get_params(self) -> dict[str, Any]:
        """Current parameters (the ``__init__`` arguments), JSON-friendly."""
        return {k: getattr(self, k) for k in self.param_defaults()}

    def set_params(self, **params: Any) -> "Estimator":
        self.check_param_names(params, self.name)
        for k, v in params.items():
            setattr(self, k, v)
        return self

    def clone(self, **params: Any) -> "Estimator":
        """A fresh estimator with the same parameters, some changed."""
        p = self.get_params()
        p.update(params)
        return type(self)(**p)

    # -- work -------------------------------------------------------------------------
    def estimate(self, trial: Trial) -> np.ndarray:
        """Attitude for every sample: (N, 4) float64 ``w, x, y, z``, sensor -> earth (ENU)."""
        sensors = trial.sensors()
        if self.tags.uses_mag and sensors.mag is None:
            raise EstimatorInputError(f"estimator '{self.name}' needs a magnetometer, trial {trial.key} has none")
        q = np.asarray(self._estimate(sensors), dtype=np.float64)
        if q.shape != (trial.n, 4):
            raise RuntimeError(f"estimator '{self.name}' returned shape {q.shape} for {trial.key}, expected ({trial.n}, 4)")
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
        sensors = []
        for trial in trials:
            if self.tags.uses_mag and trial.mag is None:
                raise EstimatorInputError(f"estimator '{self.name}' needs a magnetometer, trial {trial.key} has none")
            sensors.append(trial.sensors())
        out = [np.asarray(q, dtype=np.float64) for q in self._estimate_grid(sensors, params)]
        for trial, q in zip(trials, out):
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
