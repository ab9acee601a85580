"""Imports the modules that register imubench's own estimators (learned ones lazily)."""
from . import floors  # noqa: F401
from .base import register_estimator
from .classical import ahrs_reference, cf, ekf, madgwick, mahony, vqf_filter  # noqa: F401

# learned estimators: torch / onnxruntime are imported only when one of them is used;
# importing the declarations registers modela, modelb, modelc, gru and grucf
from .learned import declarations  # noqa: F401

register_estimator("riann", "imubench.estimators.learned.models:RIANNEstimator")
