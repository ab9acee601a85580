"""Generalisation sweeps over transformed trials (rate, sensor errors, disturbances)."""
from ..transforms import TRANSFORMS, TransformError, apply_transforms, parse_transform, resample
from .sweep import SweepResult, parse_vary, sweep

__all__ = ["SweepResult", "TRANSFORMS", "TransformError", "apply_transforms", "parse_transform", "parse_vary",
           "resample", "sweep"]
