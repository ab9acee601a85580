"""``ahrs.filters.Complementary`` as published: a cautionary reference, not imubench's CF.

It low-passes accelerometer roll/pitch against ``angles + body_rates·Δt``: body rates are
added to Euler angles as if they were Euler-angle rates, which holds only near level and for
rotations about one axis. On BROAD it reaches about 24° inclination RMSE. Use ``cf``.
"""
from __future__ import annotations

import numpy as np

from ...core.trial import Sensors
from ..base import Estimator, EstimatorTags, Param, register_estimator
from . import conventions

__all__ = ["AhrsComplementary"]


@register_estimator("ahrs-cf")
class AhrsComplementary(Estimator):
    """The defective ``ahrs.filters.Complementary`` (6D), sensor -> z-up; kept for comparison only."""

    tags = EstimatorTags(family="classical")
    param_help = {"gain": "weight of the gyro-propagated angles per sample, in [0, 1] (ahrs default 0.9)"}
    param_spec = {"gain": Param("float", 0.0, 1.0)}
    tuning = "ahrs defaults (gain = 0.9)"
    packages = ("ahrs",)
    #: checks this estimator is known to fail, with the reason (see imubench.estimators.checks)
    expected_failed_checks = {
        "check_rotation_tracked": "adds body rates to Euler angles; wrong for rotations away from level",
        "check_degenerate_samples": "divides by |acc| without a check: NaN for an exact-zero accelerometer sample",
    }

    def __init__(self, gain: float = 0.9):
        self.gain = gain

    def _estimate(self, s: Sensors) -> np.ndarray:
        return conventions.ahrs_complementary(s.gyr, s.acc, s.fs, self.gain)
