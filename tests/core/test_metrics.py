"""Metrics on hand-computed cases."""
import numpy as np
import pytest

from imubench.core import quat as Q
from imubench.core.metrics import METRICS, error_angles, evaluate
from imubench.core.trial import Trial


def make_trial(q_ref, mask=None):
    n = len(q_ref)
    acc = Q.rotate(Q.conj(np.nan_to_num(q_ref, nan=1.0)), np.array([0, 0, 9.81]))
    return Trial("unit", "case", t=np.arange(n) / 100.0, fs=100.0, gyr=np.zeros((n, 3)), acc=acc,
                 quat_ref=q_ref, eval_mask=mask)


@pytest.fixture
def ref():
    rng = np.random.default_rng(0)
    return Q.normalize(rng.normal(size=(500, 4)))


def test_pure_heading_error(ref):
    est = Q.mul(Q.from_heading(np.radians(10.0)), ref)
    m = evaluate(make_trial(ref), est)
    assert m["heading"] == pytest.approx(10.0, abs=1e-9)
    assert m["total"] == pytest.approx(10.0, abs=1e-9)
    assert m["inclination"] == pytest.approx(0.0, abs=1e-6)
    assert m["total_aligned"] == pytest.approx(0.0, abs=1e-6)
    assert m["heading_offset_deg"] == pytest.approx(10.0, abs=1e-9)


def test_pure_inclination_error():
    # reference level with random heading; estimate tilted 5° about the earth x axis
    yaw = np.linspace(-3, 3, 300)
    ref = Q.from_heading(yaw)
    est = Q.mul(Q.from_axis_angle([1, 0, 0], np.radians(5.0)), ref)
    m = evaluate(make_trial(ref), est)
    assert m["inclination"] == pytest.approx(5.0, abs=1e-9)
    assert m["heading"] == pytest.approx(0.0, abs=1e-9)
    assert m["total"] == pytest.approx(5.0, abs=1e-9)


def test_rmse_and_mask_and_nan_reference(ref):
    err = np.where(np.arange(500) < 250, 2.0, 4.0)
    est = Q.mul(Q.from_heading(np.radians(err)), ref)
    m = evaluate(make_trial(ref), est)
    assert m["heading"] == pytest.approx(np.sqrt((4 + 16) / 2), abs=1e-9)
    mask = np.arange(500) < 250
    assert evaluate(make_trial(ref, mask), est)["heading"] == pytest.approx(2.0, abs=1e-9)
    ref_nan = ref.copy()
    ref_nan[250:] = np.nan
    trial = make_trial(ref).replace(quat_ref=ref_nan)
    m = evaluate(trial, est)
    assert m["heading"] == pytest.approx(2.0, abs=1e-9) and m["n_eval"] == 250


def test_sign_of_quaternion_does_not_matter(ref):
    assert evaluate(make_trial(ref), -ref)["total"] == pytest.approx(0, abs=1e-6)


def test_yawfree_total_ignores_heading(ref):
    est = Q.mul(Q.from_heading(0.7), ref)
    assert evaluate(make_trial(ref), est)["total_yawfree"] == pytest.approx(0, abs=1e-6)


def test_non_finite_estimate_is_refused(ref):
    est = ref.copy()
    est[3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        evaluate(make_trial(ref), est)


def test_error_angles_decompose():
    e = Q.mul(Q.from_heading(0.3), Q.from_axis_angle([1, 0, 0], 0.2))
    a = error_angles(e[None], np.array([[1.0, 0, 0, 0]]))
    assert a["heading"][0] == pytest.approx(0.3) and a["inclination"][0] == pytest.approx(0.2)


def test_every_metric_is_reported(ref):
    assert set(METRICS) <= set(evaluate(make_trial(ref), ref))


def test_compiled_evaluate_equals_the_definition(synthetic_trials):
    import imubench
    from imubench.core.fastmetrics import evaluate_fast

    for trial in synthetic_trials[:6]:
        q = imubench.get_estimator("madgwick").estimate(trial)
        ref, fast = evaluate(trial, q), evaluate_fast(trial, q)
        assert set(ref) == set(fast)
        for k in ref:
            assert fast[k] == pytest.approx(ref[k], abs=1e-9), k


def test_compiled_evaluate_handles_nan_reference_and_refuses_nan_estimate(ref):
    from imubench.core.fastmetrics import evaluate_fast

    est = Q.mul(Q.from_heading(np.radians(3.0)), ref)
    ref_nan = ref.copy()
    ref_nan[100:] = np.nan
    trial = make_trial(ref).replace(quat_ref=ref_nan)
    fast, slow = evaluate_fast(trial, est), evaluate(trial, est)
    assert fast["n_eval"] == slow["n_eval"] == 100 and fast["heading"] == pytest.approx(3.0)
    assert fast["heading_offset_deg"] == pytest.approx(slow["heading_offset_deg"])
    est[7] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        evaluate_fast(trial, est)


def test_compiled_evaluate_reuses_a_trials_reference_with_the_same_bits(synthetic_trials):
    """The reference side (mask, masked and yaw-free reference) is computed once per trial and
    reused for its next estimates: interleaving trials, or clearing the memo, changes no bit, and
    the yaw-free reference computed per sample by the kernel (as the grid baseline does) equals it."""
    import imubench
    from imubench.core import fastmetrics as F

    trials = synthetic_trials[:3]
    ests = {t.name: [imubench.get_estimator(n).estimate(t) for n in ("madgwick", "mahony")] for t in trials}

    def fresh(trial, q):
        F._LAST_REFERENCE[0] = None
        return F.evaluate_fast(trial, q)

    expected = {(t.name, i): fresh(t, q) for t in trials for i, q in enumerate(ests[t.name])}
    for i in (0, 1):                                    # trial after trial, each with its own memo entry
        for t in trials:
            assert F.evaluate_fast(t, ests[t.name][i]) == expected[(t.name, i)]
    for t in trials:                                    # the same trial twice in a row: the memo is used
        first = F.evaluate_fast(t, ests[t.name][0])
        assert F._LAST_REFERENCE[0][0] is t.quat_ref
        assert F.evaluate_fast(t, ests[t.name][1]) == expected[(t.name, 1)] and first == expected[(t.name, 0)]
    t = trials[0]
    mask, ref, free = F._reference(t)
    out, off = np.empty((1, 5)), np.empty(1)
    want = np.ones(5, bool)
    F._grid_metrics(ests[t.name][0][None], ref, np.empty((0, 4)), mask, want, out, off)
    assert out[0].tolist() == [expected[(t.name, 0)][m] for m in F.FAST_METRICS]
