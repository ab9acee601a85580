"""Parameter files: tuned settings saved by ``imubench tune --save`` and read by ``imubench run --params``.

Format (JSON)::

    {
      "format": "imubench-params/1",
      "params": {"madgwick9d": {"beta": 0.12}, "mahony9d": {"kp": 0.74, "ki": 0.0012}},
      "provenance": {"madgwick9d": {"strategy": "tagp", "metric": "total", ...}}
    }

``params`` maps estimator labels (a registered name, or ``NAME@TAG`` for a labelled variant)
to parameter changes (the rest keep their defaults). ``imubench tune --save`` writes the TAGP
setting twice: as ``NAME@tagp`` (the latest tuning) and as ``NAME@tagp-DATASETS`` (per tuning
protocol, e.g. ``madgwick9d@tagp-broad``), so ``imubench run --params FILE -e
madgwick9d,madgwick9d@tagp`` shows the default and the tuned filter side by side. A bare
mapping ``{"madgwick": {"beta": 0.05}}`` is accepted too. ``provenance`` records how each
setting was found; it is informative only.
"""
from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..core.errors import UsageError
from ..estimators.base import estimator_class
from ..runner.plan import canonical_label, split_label

__all__ = ["FORMAT", "load_params", "save_params", "saved_labels", "validate_params"]

FORMAT = "imubench-params/1"


def validate_params(params: Mapping[str, Mapping[str, Any]], source: str = "parameters") -> dict[str, dict[str, Any]]:
    """Check estimator and parameter names against the registry; canonical names out."""
    if not isinstance(params, Mapping):
        raise UsageError(f"{source}: expected a mapping of estimator name to parameters, got {type(params).__name__}")
    out: dict[str, dict[str, Any]] = {}
    for name, p in params.items():
        cls = estimator_class(split_label(name)[0])  # UnknownNameError lists the valid names
        if not isinstance(p, Mapping):
            raise UsageError(f"{source}: parameters of '{name}' must be a mapping, got {type(p).__name__}")
        try:
            cls.check_param_names(p, name)
        except ValueError as exc:
            raise UsageError(f"{source}: {exc}") from None
        out[canonical_label(name)] = dict(p)
    return out


def saved_labels(estimator: str, datasets: list[str] | str) -> list[str]:
    """The labels ``tune --save`` writes: ``NAME@tagp`` and ``NAME@tagp-DATASETS``
    (``madgwick@tagp``, ``madgwick@tagp-broad+repoimu:train``)."""
    protocol = "+".join(datasets) if not isinstance(datasets, str) else datasets
    name = split_label(estimator)[0]
    return [f"{name}@tagp", f"{name}@tagp-{protocol}"]


def load_params(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """``{estimator: {param: value}}`` from a parameter file (validated against the registry).

    This is the loader for ``imubench run --params FILE``; the result goes straight into
    ``imubench.run(params=...)``.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"parameter file not found: {p}") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{p}: not valid JSON ({exc})") from None
    if isinstance(doc, dict) and "params" in doc and "format" in doc:
        if doc["format"] != FORMAT:
            raise UsageError(f"{p}: unsupported format {doc['format']!r} (this imubench reads {FORMAT!r})")
        doc = doc["params"]
    return validate_params(doc, str(p))


def save_params(path: str | os.PathLike, params: Mapping[str, Mapping[str, Any]],
                provenance: Mapping[str, Any] | None = None, merge: bool = True) -> Path:
    """Write (or, with ``merge``, update) a parameter file; other estimators' entries are kept."""
    p = Path(path)
    params = validate_params(params, str(p))
    doc: dict[str, Any] = {"format": FORMAT, "params": {}, "provenance": {}}
    if merge and p.exists():
        old = json.loads(p.read_text())
        if isinstance(old, dict) and old.get("format") == FORMAT:
            doc["params"].update(old.get("params", {}))
            doc["provenance"].update(old.get("provenance", {}))
        elif isinstance(old, dict):
            doc["params"].update(validate_params(old, str(p)))
    doc["params"].update(params)
    for name in params:
        if provenance and name in provenance:
            doc["provenance"][name] = provenance[name]
        else:
            doc["provenance"].pop(name, None)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=False) + "\n")
    tmp.replace(p)
    return p
