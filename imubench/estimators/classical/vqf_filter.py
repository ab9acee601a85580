"""VQF (Laidig & Seel 2023) through the ``vqf`` package: online (causal) and offline (acausal).

VQF runs with one fixed sampling period ``Ts = 1/fs`` (the trial's nominal rate). Parameters
here are VQF's own, in snake case; the rest keep VQF's defaults. Outputs are sensor -> ENU.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ...core.trial import Sensors
from ..base import Estimator, EstimatorTags, Param, register_estimator
from . import conventions
from ._common import as_bool

__all__ = ["VQF6D", "VQF9D", "VQFOffline", "VQFOffline9D"]

_HELP = {
    "tau_acc": "time constant of the accelerometer (tilt) correction, s",
    "motion_bias_est": "gyroscope-bias estimation during motion",
    "rest_bias_est": "gyroscope-bias estimation at rest",
}
_HELP9 = {
    **_HELP,
    "tau_mag": "time constant of the magnetometer (heading) correction, s",
    "mag_dist_rejection": "magnetic disturbance detection and rejection",
}
# VQF asserts tau > 0 in native code (a worker abort), so tau_acc <= 0 is refused before it
_SPEC = {"tau_acc": Param("float", 0.0, low_open=True), "motion_bias_est": Param("bool"),
         "rest_bias_est": Param("bool")}
_SPEC9 = {**_SPEC, "tau_mag": Param("float"), "mag_dist_rejection": Param("bool")}


class _VQFBase(Estimator):
    tuning = "VQF's defaults (τ_acc = 3 s, τ_mag = 9 s)"
    packages = ("vqf",)
    offline = False

    def vqf_params(self) -> dict[str, Any]:
        p = {"tauAcc": float(self.tau_acc), "motionBiasEstEnabled": as_bool(self.motion_bias_est),
             "restBiasEstEnabled": as_bool(self.rest_bias_est)}
        if self.tags.uses_mag:
            p.update(tauMag=float(self.tau_mag), magDistRejectionEnabled=as_bool(self.mag_dist_rejection))
        return p

    def _estimate(self, s: Sensors) -> np.ndarray:
        run = conventions.vqf_offline if self.offline else conventions.vqf_online
        return run(s.gyr, s.acc, s.mag if self.tags.uses_mag else None, 1.0 / s.fs, self.vqf_params())


@register_estimator("vqf")
class VQF6D(_VQFBase):
    """VQF 6D (online, causal): tilt from accelerometer, gyro bias estimation; heading arbitrary."""

    tags = EstimatorTags(family="classical")
    param_help = dict(_HELP)
    param_spec = dict(_SPEC)

    def __init__(self, tau_acc: float = 3.0, motion_bias_est: bool = True, rest_bias_est: bool = True):
        self.tau_acc = tau_acc
        self.motion_bias_est = motion_bias_est
        self.rest_bias_est = rest_bias_est


@register_estimator("vqf9d")
class VQF9D(_VQFBase):
    """VQF 9D (online, causal): plus heading from the magnetometer with disturbance rejection."""

    tags = EstimatorTags(family="classical", uses_mag=True, estimates_heading=True)
    param_help = dict(_HELP9)
    param_spec = dict(_SPEC9)

    def __init__(self, tau_acc: float = 3.0, tau_mag: float = 9.0, motion_bias_est: bool = True,
                 rest_bias_est: bool = True, mag_dist_rejection: bool = True):
        self.tau_acc = tau_acc
        self.tau_mag = tau_mag
        self.motion_bias_est = motion_bias_est
        self.rest_bias_est = rest_bias_est
        self.mag_dist_rejection = mag_dist_rejection


@register_estimator("vqf-offline")
class VQFOffline(VQF6D):
    """Offline VQF 6D (``vqf.offlineVQF``: forward-backward over the whole trial, ACAUSAL)."""

    tags = EstimatorTags(family="classical", causal=False)
    offline = True


@register_estimator("vqf9d-offline")
class VQFOffline9D(VQF9D):
    """Offline VQF 9D (``vqf.offlineVQF`` with magnetometer, ACAUSAL)."""

    tags = EstimatorTags(family="classical", uses_mag=True, estimates_heading=True, causal=False)
    offline = True
