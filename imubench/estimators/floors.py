"""The two floors every estimator must beat: pure gyroscope integration and pure accelerometer tilt."""
from __future__ import annotations

import numpy as np

from ..core import quat as Q
from ..core.quat import UP, tilt_from_acc
from ..core.trial import Sensors
from .base import Estimator, EstimatorTags, Param, register_estimator


@register_estimator("gyro")
class GyroIntegration(Estimator):
    """Strapdown gyroscope integration from the initial accelerometer tilt; drifts without bound."""

    tags = EstimatorTags(family="baseline")
    param_help = {"init_samples": "samples of accelerometer averaged for the initial tilt"}
    param_spec = {"init_samples": Param("int", 1)}
    tuning = "no gains"

    def __init__(self, init_samples: int = 1):
        self.init_samples = init_samples

    def _estimate(self, s: Sensors) -> np.ndarray:
        q0 = tilt_from_acc(np.mean(s.acc[: max(1, int(self.init_samples))], axis=0))
        return Q.integrate_gyro(q0, s.gyr, s.dt)


@register_estimator("acc")
class AccelerometerTilt(Estimator):
    """Inclination from the accelerometer alone, sample by sample; wrong whenever the sensor accelerates.
    An exact-zero sample repeats the previous direction (level before the first non-zero one)."""

    tags = EstimatorTags(family="baseline")
    param_help = {}
    tuning = "no gains"

    def __init__(self):
        pass

    def _estimate(self, s: Sensors) -> np.ndarray:
        # an exact-zero sample (free fall, a dropped reading) has no direction: hold the last one
        acc = np.array(s.acc)
        zero = ~np.any(acc != 0.0, axis=1)
        if zero.any():
            idx = np.where(~zero, np.arange(len(acc)), 0)
            np.maximum.accumulate(idx, out=idx)
            acc = acc[idx]
            acc[~np.any(acc != 0.0, axis=1)] = UP  # leading zeros: level
        return tilt_from_acc(acc)
