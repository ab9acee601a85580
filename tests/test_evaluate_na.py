"""``imubench.evaluate`` says n/a (None, with the reason in ``out["na"]``) for the heading
metrics of an estimator that does not observe heading, or on a trial whose reference has none."""
import math

import pytest

import imubench
from imubench.core.metrics import METRICS, not_applicable
from imubench.estimators import EstimatorTags


@pytest.fixture(scope="module")
def trial():
    return imubench.load_dataset("synthetic", trials="combined_100hz")[0]


@pytest.mark.parametrize("given", ["instance", "tags", "name"])
def test_6d_estimator_heading_metrics_are_na(trial, given):
    est = imubench.get_estimator("madgwick")
    q = est.estimate(trial)
    m = imubench.evaluate(trial, q, {"instance": est, "tags": est.tags, "name": "madgwick"}[given])
    assert m["total"] is None and m["heading"] is None
    assert set(m["na"]) == {"total", "heading"} and "does not observe heading" in m["na"]["total"]
    for name in ("inclination", "total_aligned", "total_yawfree"):
        assert math.isfinite(m[name])
    raw = imubench.evaluate(trial, q)       # without the estimator the trial alone decides
    assert math.isfinite(raw["total"]) and raw["na"] == {} and raw["inclination"] == m["inclination"]


def test_9d_estimator_keeps_heading_metrics(trial):
    est = imubench.get_estimator("madgwick9d")
    m = imubench.evaluate(trial, est.estimate(trial), est)
    assert m["na"] == {} and all(math.isfinite(m[k]) for k in METRICS)


def test_trial_without_reference_heading_is_na_for_every_estimator(trial):
    no_heading = trial.replace(heading_valid=False)
    est = imubench.get_estimator("madgwick9d")
    for given in (None, est):
        m = imubench.evaluate(no_heading, est.estimate(no_heading), given)
        assert m["total"] is None and m["heading"] is None and "no meaningful heading" in m["na"]["heading"]
    assert not_applicable(no_heading, True) == not_applicable(no_heading) == m["na"]
    assert not_applicable(trial, EstimatorTags().estimates_heading) == {
        k: "the estimator does not observe heading (6D or yaw-free): its heading is arbitrary"
        for k, mt in METRICS.items() if mt.needs_heading}
