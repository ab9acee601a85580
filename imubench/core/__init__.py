"""Trial model, quaternion maths and metrics: the lowest layer, imports nothing else of imubench.

Depends on numpy, and on numba for :mod:`imubench.core.fastmetrics` (the compiled twin of
:mod:`imubench.core.metrics`, kept next to its definition so the parity test sits with both).
"""
from .metrics import METRICS, Metric, evaluate
from .trial import Sensors, Trial, TrialValidationError

__all__ = ["METRICS", "Metric", "evaluate", "Sensors", "Trial", "TrialValidationError"]
