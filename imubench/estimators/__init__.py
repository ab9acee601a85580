"""Estimators: the contract, the registry, the floors, classical filters and learned networks."""
from .base import (
                   Estimator,
                   EstimatorInputError,
                   EstimatorTags,
                   Param,
                   UnknownNameError,
                   estimator_class,
                   get_estimator,
                   list_estimators,
                   register_estimator,
)

__all__ = ["Estimator", "EstimatorInputError", "EstimatorTags", "Param", "UnknownNameError", "estimator_class",
           "get_estimator", "list_estimators", "register_estimator"]
