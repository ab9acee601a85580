"""Parameter grids from the command line: ``beta=0.01:0.30:30``, ``kp=0.5,1,2``, ``legacy_c=true,false``.

- ``NAME=START:STOP:COUNT``: COUNT values evenly spaced from START to STOP, both included
  (``beta=0.01:0.30:30`` is BROAD's grid 0.01, 0.02, …, 0.30);
- ``NAME=START:STOP:COUNT:log``: geometrically spaced (START, STOP > 0);
- ``NAME=V1,V2,...``: a list; values are numbers, ``true``/``false``, ``none`` or text.

Several axes make the Cartesian product (first axis slowest). Numbers are rounded to 12
significant digits so that ``0.12`` is ``0.12``, not ``0.12000000000000001``.
"""
from __future__ import annotations

import itertools
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..core.errors import UsageError

__all__ = ["parse_axis", "parse_grid", "expand", "parse_value"]


def parse_value(text: str) -> Any:
    """A scalar from the command line: int, float, bool, None or the text itself."""
    t = text.strip()
    low = t.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("none", "null"):
        return None
    try:
        return int(t)
    except ValueError:
        pass
    try:
        return float(t)
    except ValueError:
        return t


def _round(x: float) -> float:
    return float(f"{x:.12g}")


def parse_axis(spec: str) -> tuple[str, list[Any]]:
    """``"beta=0.01:0.30:30"`` -> ``("beta", [0.01, ..., 0.3])``."""
    name, sep, body = spec.partition("=")
    name = name.strip()
    if not sep or not name or not body.strip():
        raise UsageError(f"grid axis {spec!r}: expected NAME=START:STOP:COUNT or NAME=V1,V2,...")
    if ":" in body:
        parts = [p.strip() for p in body.split(":")]
        log = len(parts) == 4 and parts[3].lower() == "log"
        if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
            raise UsageError(f"grid axis {spec!r}: a range is START:STOP:COUNT or START:STOP:COUNT:log")
        try:
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise UsageError(f"grid axis {spec!r}: START, STOP must be numbers and COUNT an integer") from None
        if count < 1:
            raise UsageError(f"grid axis {spec!r}: COUNT must be >= 1")
        if log:
            if not (start > 0 and stop > 0):
                raise UsageError(f"grid axis {spec!r}: a log range needs START, STOP > 0")
            vals = np.geomspace(start, stop, count)
        else:
            vals = np.linspace(start, stop, count)
        return name, [_round(v) for v in vals]
    vals = [parse_value(v) for v in body.split(",") if v.strip()]
    vals = [_round(v) if isinstance(v, float) else v for v in vals]
    if not vals:
        raise UsageError(f"grid axis {spec!r}: no values")
    return name, vals


def parse_grid(specs: Iterable[str]) -> dict[str, list[Any]]:
    """Axes {name: values} from ``--grid`` options (a name may appear once)."""
    axes: dict[str, list[Any]] = {}
    for spec in specs:
        name, vals = parse_axis(spec)
        if name in axes:
            raise UsageError(f"grid axis '{name}' given twice")
        axes[name] = vals
    if not axes:
        raise UsageError("empty grid: give at least one --grid NAME=...")
    return axes


def expand(axes: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """The settings of a grid: Cartesian product of the axes, first axis slowest."""
    names = list(axes)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(axes[n] for n in names))]
