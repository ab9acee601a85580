"""One declaration per learned model, read by the estimator registry, the trainer and ``imubench train``.

A :class:`LearnedModel` names the architecture (the registry name, ``--model`` and a checkpoint's
``arch``), its network class (with its constructor defaults, and optional overrides), its
estimator class, whether it trains on windows or on sequences, and its default training options.
:func:`declare_learned_model` records it and registers the estimator; nothing else has to change
for a new model to be listed by ``imubench estimators``, trained by ``imubench train --model NAME``
(in a plugin: ``--plugin FILE.py``), saved and loaded as a checkpoint and reproduced. This module
imports no torch: classes may be given as lazy ``"module:Class"`` targets.

The network class must set ``arch = name``, take its widths as constructor arguments and return
them from ``config()``; a window network has ``window`` (samples) and ``forward(acc, gyr, fs)``,
a sequence network ``forward(acc, gyr, dt, state) -> (q, state)``
(:mod:`~imubench.estimators.learned.networks`). The estimator class must set ``arch = name`` and
provide ``from_network`` (:mod:`~imubench.estimators.learned.models`' bases do).
"""
from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ...core.errors import UsageError
from ..base import register_estimator

__all__ = ["LearnedModel", "declare_learned_model", "learned_model", "learned_model_names", "KINDS"]

#: how a model trains: one attitude per window of samples, or one per sample of a sequence
KINDS = ("window", "sequence")


def _load(target: type | Callable | str) -> Any:
    if not isinstance(target, str):
        return target
    module, _, attr = target.partition(":")
    obj = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


@dataclass(frozen=True)
class LearnedModel:
    """Everything imubench needs to know about one learned model.

    - ``name``: architecture name (estimator registry, ``--model``, checkpoint ``arch``);
    - ``network``, ``estimator``: the classes, or lazy ``"module:Class"`` targets;
    - ``kind``: ``"window"`` (Models A/B/C) or ``"sequence"`` (the GRUs);
    - ``network_defaults``: constructor arguments applied under ``--net`` (else the class's defaults);
    - ``batch_size``: default windows or sequences per training batch (None: 500 windows / 32 sequences);
    - ``grad_clip``: default maximum gradient norm (None: off for windows, 1.0 for sequences);
    - ``advance``: for ``--burn-in``, ``advance(net, acc, gyr, dt, state)`` runs the network without
      gradient and advances its state (numpy arrays) in place; None: the model has no burn-in;
    """

    name: str
    network: type | str
    estimator: type | str
    kind: str
    network_defaults: Mapping[str, Any] = field(default_factory=dict)
    batch_size: int | None = None
    grad_clip: float | None = None
    advance: Callable | str | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"learned model {self.name!r}: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        object.__setattr__(self, "name", self.name.strip().lower())

    @property
    def is_sequence(self) -> bool:
        return self.kind == "sequence"

    @property
    def default_batch_size(self) -> int:
        return int(self.batch_size or (32 if self.is_sequence else 500))

    @property
    def default_grad_clip(self) -> float:
        if self.grad_clip is None:
            return 1.0 if self.is_sequence else 0.0
        return float(self.grad_clip)

    def network_class(self) -> type:
        """The network class (imported on first use); its ``arch`` must be ``name``."""
        return self._checked(_load(self.network), "network")

    def estimator_class(self) -> type:
        """The estimator class (imported on first use); its ``arch`` must be ``name``."""
        return self._checked(_load(self.estimator), "estimator")

    def advance_function(self) -> Callable | None:
        return None if self.advance is None else _load(self.advance)

    def build(self, **config: Any):
        """A network with ``network_defaults`` overridden by ``config``."""
        return self.network_class()(**{**self.network_defaults, **config})

    def _checked(self, cls: type, what: str) -> type:
        if getattr(cls, "arch", None) != self.name:
            raise TypeError(f"learned model {self.name!r}: its {what} class {cls.__qualname__} has arch "
                            f"{getattr(cls, 'arch', None)!r}, expected {self.name!r}")
        return cls


_MODELS: dict[str, LearnedModel] = {}


def declare_learned_model(model: LearnedModel) -> LearnedModel:
    """Record ``model`` and register its estimator under ``model.name``; declaring the same
    declaration again is a no-op, another one under a taken name raises."""
    have = _MODELS.get(model.name)
    if have is not None:
        if have == model:
            return have
        raise UsageError(f"learned model {model.name!r} is declared twice, differently ({have} and {model})")
    _MODELS[model.name] = model
    if isinstance(model.estimator, str):
        register_estimator(model.name, model.estimator)
    else:
        register_estimator(model.name)(model.estimator)
    return model


def learned_model(name: str) -> LearnedModel:
    """The declaration of ``name`` (case-insensitive); ValueError listing the declared ones."""
    key = name.strip().lower()
    if key not in _MODELS:
        raise ValueError(f"unknown model '{name}'; models: {', '.join(_MODELS)}")
    return _MODELS[key]


def learned_model_names() -> list[str]:
    """Declared model names, in declaration order (imubench's own first)."""
    return list(_MODELS)


# imubench's own: Models A, B, C (Golroudbari & Sabour 2023), the RIANN-style GRU, the GRU-gated CF
_M, _N = "imubench.estimators.learned.models", "imubench.estimators.learned.networks"
for _decl in (
    LearnedModel("modela", f"{_N}:ModelA", f"{_M}:ModelAEstimator", "window"),
    LearnedModel("modelb", f"{_N}:ModelB", f"{_M}:ModelBEstimator", "window"),
    LearnedModel("modelc", f"{_N}:ModelC", f"{_M}:ModelCEstimator", "window"),
    LearnedModel("gru", f"{_N}:RiannGRU", f"{_M}:GRUEstimator", "sequence", advance=f"{_M}:gru_advance"),
    LearnedModel("grucf", f"{_N}:GatedCF", f"{_M}:GatedCFEstimator", "sequence", advance=f"{_M}:gatedcf_advance"),
):
    declare_learned_model(_decl)
