"""imubench: a benchmarking harness for IMU attitude estimators.

Python API (the CLI is a thin layer over it)::

    import imubench
    trials = imubench.load_dataset("synthetic")
    est = imubench.get_estimator("madgwick", beta=0.05)
    q = est.estimate(trials[0])          # (N, 4) w,x,y,z, sensor -> earth
    m = imubench.evaluate(trials[0], q, est)  # {"inclination": deg, "total": None (n/a: 6D), ...}
    df = imubench.run(estimators=["madgwick"], datasets=["synthetic"])
"""
__version__ = "0.1.0"

from .core.metrics import evaluate as _evaluate  # noqa: E402
from .core.metrics import not_applicable as _not_applicable  # noqa: E402
from .core.trial import Trial, TrialValidationError  # noqa: E402
from .datasets import list_datasets, load_dataset  # noqa: E402
from .estimators import get_estimator, list_estimators  # noqa: E402


def evaluate(trial, q_est, estimator=None) -> dict:
    """Per-trial metrics (RMSE, degrees) of an estimate (N, 4, sensor -> earth) on ``trial``.

    ``estimator``: the :class:`~imubench.estimators.Estimator` that made ``q_est``, its
    :class:`~imubench.estimators.EstimatorTags`, or a registered name. A metric that needs
    heading is ``None`` (n/a, as in the tables) when the estimator does not observe heading (6D
    filters, yaw-free networks) or the trial's reference has none; without ``estimator`` only the
    trial decides. ``out["na"]`` maps each n/a metric to the reason. Also returned:
    ``heading_offset_deg`` (removed for ``total_aligned``) and ``n_eval`` (samples scored).
    """
    from .estimators import EstimatorTags, estimator_class
    if estimator is None or isinstance(estimator, EstimatorTags):
        tags = estimator
    elif isinstance(estimator, str):
        tags = estimator_class(estimator).tags
    else:
        tags = estimator.tags
    out = _evaluate(trial, q_est)
    na = _not_applicable(trial, None if tags is None else tags.estimates_heading)
    out.update(dict.fromkeys(na))
    out["na"] = na
    return out


def run(*args, **kwargs):
    """Run estimators over datasets; see :func:`imubench.runner.api.run`."""
    from .runner.api import run as _run
    return _run(*args, **kwargs)


__all__ = ["Trial", "TrialValidationError", "evaluate", "get_estimator", "list_datasets", "list_estimators",
           "load_dataset", "run", "__version__"]
