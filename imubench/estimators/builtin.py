"""Imports the modules that register imubench's own estimators (learned ones lazily)."""
from . import floors  # noqa: F401

# learned estimators: torch / onnxruntime are imported only when one of them is used
from .base import register_estimator  # noqa: E402
from .classical import ahrs_reference, cf, ekf, madgwick, mahony, vqf_filter  # noqa: F401

for _name, _cls in (("modela", "ModelAEstimator"), ("modelb", "ModelBEstimator"), ("modelc", "ModelCEstimator"),
                    ("gru", "GRUEstimator"), ("grucf", "GatedCFEstimator"), ("riann", "RIANNEstimator")):
    register_estimator(_name, f"imubench.estimators.learned.models:{_cls}")
