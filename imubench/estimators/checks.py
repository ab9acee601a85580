"""Conformance checks for every registered estimator (scikit-learn's ``check_estimator`` style).

Each check takes a fresh estimator and raises ``AssertionError`` with a reason when the
estimator breaks the contract. :data:`CHECKS` lists them with the tags they need (a heading
check only for ``uses_mag and estimates_heading``, a causality check only for causal or
windowed estimators, ...). The trials are small, deterministic and built here from ``core``
alone (exact ground truth, ENU, magnetic north along +y).

Per-estimator configuration, read from the estimator class (lazily imported classes work the
same, nothing is imported before a check runs):

- ``expected_failed_checks: dict[str, str]``: checks known to fail, with the reason
  (merged with :data:`KNOWN_FAILURES` for estimators whose modules are not ours);
- ``check_params: dict``: parameters for fast checks (e.g. a tiny network);
- trainable estimators (``tags.trainable``) get ``fit(trials)`` on :func:`training_trials`
  before each check, when they have a ``fit`` method.

In pytest, ``@parametrize_with_checks()`` makes one case per (estimator, check), skipped
when the tags exclude the check; outside pytest, :func:`check_estimator` returns one
:class:`CheckResult` per check.
"""
from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import cache

import numpy as np

from ..core import quat as Q
from ..core.constants import NOMINAL_GRAVITY as GRAVITY  # the check trials' gravity, m/s²
from ..core.metrics import evaluate
from ..core.trial import Trial
from .base import Estimator, EstimatorInputError, EstimatorTags, estimator_class, list_estimators

__all__ = ["Check", "CHECKS", "CheckResult", "KNOWN_FAILURES", "check_estimator", "checks_for", "default_check_names",
           "parametrize_with_checks", "run_check", "training_trials", "make_estimator"]

#: Earth's field in the check trials, ENU µT: north along +y, dipping down.
FIELD_ENU = np.array([0.0, 20.0, -44.0])

#: largest change of a quaternion component allowed in ``check_causal`` (float32 rounding)
CAUSAL_TOL = 1e-4

#: Expected failures of estimators defined outside ``imubench.estimators.classical``.
KNOWN_FAILURES: dict[str, dict[str, str]] = {
    "gyro": {c: "pure integration keeps the error of its start (first-sample tilt): it never converges"
             for c in ("check_static_tilt", "check_zero_gyro")},
    "acc": {"check_rotation_tracked": "accelerometer tilt has no heading: rotation about the vertical is lost"},
}


# -- check trials ---------------------------------------------------------------------------
def _sines(rng: np.random.Generator, t: np.ndarray, rms: float, fmax: float) -> np.ndarray:
    out = np.zeros((len(t), 3))
    for axis in range(3):
        f = rng.uniform(0.2, fmax, size=3)
        ph = rng.uniform(0, 2 * np.pi, size=3)
        out[:, axis] = rms * np.sqrt(2.0 / 3.0) * np.sum(np.sin(2 * np.pi * f * t[:, None] + ph), axis=1)
    return out


def _trial(name: str, t: np.ndarray, fs: float, omega: np.ndarray, lin_acc: np.ndarray, q0: np.ndarray,
           seed: int, noise: bool = True, mag: bool = True, eval_mask: np.ndarray | None = None) -> Trial:
    """Sensor data of a prescribed motion: body rate ``omega`` (N, 3) rad/s, earth-frame linear
    acceleration ``lin_acc`` (N, 3) m/s², start ``q0``; exact strapdown reference."""
    q = Q.integrate_gyro(q0, omega, 1.0 / fs)
    conj = Q.conj(q)
    rng = np.random.default_rng(seed)
    n = len(t)
    gyr = omega + (rng.normal(scale=0.002, size=(n, 3)) if noise else 0.0)
    acc_noise = rng.normal(scale=0.02, size=(n, 3)) if noise else 0.0
    acc = Q.rotate(conj, lin_acc + np.array([0.0, 0.0, GRAVITY])) + acc_noise
    m = Q.rotate(conj, np.broadcast_to(FIELD_ENU, (n, 3))) + (rng.normal(scale=0.2, size=(n, 3)) if noise else 0.0)
    return Trial(dataset="checks", name=name, t=t, fs=fs, gyr=gyr, acc=acc, mag=m if mag else None, quat_ref=q,
                 eval_mask=eval_mask)


@cache
def static_tilt_trial(fs: float = 100.0, zero_gyro: bool = False) -> Trial:
    """A sensor set down at 35° inclination: 0.5 s of horizontal linear acceleration (up to
    4 m/s², so the first samples' tilt is ~20° off and every estimator starts wrong), then
    29.5 s at rest; evaluated over the last 5 s. With ``zero_gyro`` the gyroscope reads
    exactly 0.0 throughout."""
    n = int(round(30.0 * fs))
    t = np.arange(n) / fs
    jolt = np.where(t < 0.5, np.cos(np.pi * t) ** 2, 0.0)[:, None] * np.array([2.0, -0.8, 0.0])
    q0 = Q.mul(Q.from_heading(0.7), Q.from_axis_angle([1.0, -0.4, 0.0], np.radians(35.0)))
    tr = _trial(f"static_tilt_{fs:g}hz{'_zero_gyro' if zero_gyro else ''}", t, fs, np.zeros((n, 3)), jolt, q0,
                seed=12, eval_mask=t >= 25.0)
    if zero_gyro:
        tr = tr.replace(gyr=np.zeros((n, 3)))
    return tr


@cache
def rotation_trial(fs: float = 100.0) -> Trial:
    """2 s rest, 6 s at 60°/s about the tilted axis (1, 0.5, 0.8) (360°), 2 s rest; no linear
    acceleration, noise-free: the sensors agree exactly with the reference."""
    n = int(round(10.0 * fs))
    t = np.arange(n) / fs
    axis = np.array([1.0, 0.5, 0.8]) / np.linalg.norm([1.0, 0.5, 0.8])
    omega = np.where(((t >= 2.0) & (t < 8.0))[:, None], np.radians(60.0) * axis, 0.0)
    q0 = Q.mul(Q.from_heading(-0.4), Q.from_axis_angle([0.0, 1.0, 0.0], np.radians(15.0)))
    return _trial("rotation_about_axis", t, fs, omega, np.zeros((n, 3)), q0, seed=13, noise=False)


@cache
def heading_trial(fs: float = 100.0) -> Trial:
    """Static at heading 60° and 20° tilt for 5 s, a 120° turn about the vertical in 3 s, then
    static at heading 180°; magnetic north along +y. Evaluated over the last 5 s."""
    n = int(round(30.0 * fs))
    t = np.arange(n) / fs
    turning = (t >= 5.0) & (t < 8.0)
    q0 = Q.mul(Q.from_heading(np.radians(60.0)), Q.from_axis_angle([1.0, 0.3, 0.0], np.radians(20.0)))
    # a rotation about the earth vertical, as a body rate: Rᵀ e_z · rate
    q_tmp = Q.integrate_gyro(q0, np.zeros((n, 3)), 1.0 / fs)
    up_body = Q.rotate(Q.conj(q_tmp), np.array([0.0, 0.0, 1.0]))
    omega = np.where(turning[:, None], np.radians(40.0) * up_body, 0.0)
    return _trial("heading", t, fs, omega, np.zeros((n, 3)), q0, seed=14, eval_mask=t >= 25.0)


@cache
def motion_trial(fs: float = 100.0, mag: bool = True) -> Trial:
    """20 s of mixed rotation and translation with rest phases; the general-purpose trial."""
    n = int(round(20.0 * fs))
    t = np.arange(n) / fs
    rng = np.random.default_rng(15)
    gate = (np.clip((t - 2.0) / 1.0, 0, 1) * np.clip((18.0 - t) / 1.0, 0, 1))[:, None]
    gate = gate * np.where(((t > 9.0) & (t < 11.0))[:, None], 0.0, 1.0)
    omega = _sines(rng, t, np.radians(60.0), 1.0) * gate
    lin = _sines(rng, t, 1.5, 1.5) * gate
    q0 = Q.mul(Q.from_heading(1.1), Q.from_axis_angle([0.2, 1.0, 0.0], np.radians(25.0)))
    return _trial(f"motion_{'9d' if mag else '6d'}", t, fs, omega, lin, q0, seed=16, mag=mag)


@cache
def degenerate_trial() -> Trial:
    """The motion trial with exact-zero accelerometer, magnetometer and gyroscope samples."""
    tr = motion_trial()
    gyr, acc, mag = tr.gyr.copy(), tr.acc.copy(), tr.mag.copy()
    acc[[300, 301, 302, 1200]] = 0.0
    mag[[400, 401, 1500]] = 0.0
    gyr[np.r_[0:50, 950:1100]] = 0.0
    return tr.replace(gyr=gyr, acc=acc, mag=mag, name="degenerate_samples")


def training_trials() -> list[Trial]:
    """What trainable estimators are fitted on before a check (small and fast)."""
    return [motion_trial(mag=True), static_tilt_trial()]


# -- the checks -------------------------------------------------------------------------------
def _deg(x: float) -> str:
    return f"{x:.3g}°"


def _tail(trial: Trial, q: np.ndarray, metric: str) -> float:
    return evaluate(trial, q)[metric]


def check_output_contract(est: Estimator) -> None:
    """(N, 4) float64 finite unit quaternions, on 6D and 9D inputs."""
    for tr in ([motion_trial(mag=True)] if est.tags.uses_mag else [motion_trial(mag=False), motion_trial(mag=True)]):
        q = est.estimate(tr)
        assert isinstance(q, np.ndarray) and q.dtype == np.float64, f"output dtype {getattr(q, 'dtype', type(q))}"
        assert q.shape == (tr.n, 4), f"output shape {q.shape}, expected {(tr.n, 4)}"
        assert np.all(np.isfinite(q)), f"{int((~np.isfinite(q)).any(axis=1).sum())} non-finite rows on {tr.name}"
        err = np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0))
        assert err < 1e-6, f"not unit quaternions: max | |q| - 1 | = {err:.2e} on {tr.name}"


def check_static_tilt(est: Estimator) -> None:
    """A static tilted sensor converges to the true inclination from a wrong start
    (< 0.5° RMSE over the last 5 s, at 50 and 285.7 Hz)."""
    for fs in (50.0, 285.714):
        tr = static_tilt_trial(fs)
        e = _tail(tr, est.estimate(tr), "inclination")
        assert e < 0.5, f"inclination {_deg(e)} after 25 s at rest at {fs:g} Hz (expected < 0.5°)"


def check_zero_gyro(est: Estimator) -> None:
    """As ``check_static_tilt`` with the static gyroscope exactly zero (``ahrs``' Madgwick and
    Mahony skip every update then and never converge); output stays finite."""
    tr = static_tilt_trial(100.0, zero_gyro=True)
    q = est.estimate(tr)
    assert np.all(np.isfinite(q)), "non-finite output with exact-zero gyroscope samples"
    e = _tail(tr, q, "inclination")
    assert e < 0.5, f"inclination {_deg(e)} after 25 s at rest with exact-zero gyroscope (expected < 0.5°)"


def check_rotation_tracked(est: Estimator) -> None:
    """A 360° rotation about a known tilted axis is tracked: total error < 1° (6D: after
    removing one constant heading offset; 9D: as is)."""
    tr = rotation_trial()
    q = est.estimate(tr)
    m = evaluate(tr, q)
    metric = "total" if (est.tags.estimates_heading and est.tags.uses_mag) else "total_aligned"
    assert m[metric] < 1.0, f"{metric} {_deg(m[metric])} on a rotation about a known axis (expected < 1°)"
    # the estimated rotation between the rests is the true one (360° about the axis)
    i, j = int(1.5 * tr.fs), int(9.5 * tr.fs)
    rel_est = Q.mul(Q.conj(q[i]), q[j])
    rel_ref = Q.mul(Q.conj(tr.quat_ref[i]), tr.quat_ref[j])
    ang = math.degrees(2 * math.acos(min(1.0, abs(float(np.dot(rel_est, rel_ref))))))
    assert ang < 1.0, f"sensor-frame rotation between the rests off by {_deg(ang)}"


def check_heading_north(est: Estimator) -> None:
    """9D: the heading points to magnetic north (+y, ENU), also after a 120° turn
    (heading and total error < 1° over the last 5 s)."""
    tr = heading_trial()
    m = evaluate(tr, est.estimate(tr))
    assert m["heading"] < 1.0 and m["total"] < 1.0, \
        f"heading {_deg(m['heading'])}, total {_deg(m['total'])} with north along +y (expected < 1°)"


def check_degenerate_samples(est: Estimator) -> None:
    """Exact-zero accelerometer, magnetometer and gyroscope samples give finite unit output."""
    tr = degenerate_trial()
    if not est.tags.uses_mag:
        tr = tr.replace(mag=None)
    q = est.estimate(tr)
    bad = ~np.all(np.isfinite(q), axis=1)
    assert not bad.any(), f"non-finite output at samples {np.flatnonzero(bad)[:5].tolist()} (exact-zero inputs)"
    err = np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0))
    assert err < 1e-6, f"not unit quaternions after degenerate samples (max | |q| - 1 | = {err:.2e})"


def check_input_not_mutated(est: Estimator) -> None:
    """The trial's arrays are unchanged after estimating."""
    tr = motion_trial(mag=True)
    before = {k: np.array(getattr(tr, k), copy=True) for k in ("t", "gyr", "acc", "mag", "quat_ref", "eval_mask")}
    try:
        est.estimate(tr)
    except ValueError as exc:  # a Trial's arrays are read-only: writing raises
        if "read-only" in str(exc):
            raise AssertionError(f"estimate() writes into the trial's arrays ({exc})") from None
        raise
    for k, v in before.items():
        assert np.array_equal(getattr(tr, k), v), f"estimate() changed trial.{k}"


def check_deterministic(est: Estimator) -> None:
    """The same result twice, and from a clone."""
    tr = motion_trial(mag=est.tags.uses_mag)
    a = est.estimate(tr)
    b = est.estimate(tr)
    c = est.clone().estimate(tr)
    assert np.array_equal(a, b), f"two runs differ by up to {np.max(np.abs(a - b)):.2e}"
    assert np.array_equal(a, c), f"a clone differs by up to {np.max(np.abs(a - c)):.2e}"


def check_params(est: Estimator) -> None:
    """Parameters are recordable: JSON-serialisable, documented in ``param_help``, declared in
    ``param_spec`` with the defaults inside their range, and a clone from ``get_params()`` has the
    same parameters."""
    params = est.get_params()
    try:
        json.dumps(params)
    except TypeError as exc:
        raise AssertionError(f"get_params() is not JSON-serialisable: {exc}") from None
    missing = set(params) - set(type(est).param_help)
    assert not missing, f"param_help does not document: {', '.join(sorted(missing))}"
    undeclared = set(params) - set(type(est).param_spec)
    assert not undeclared, f"param_spec does not declare the type and range of: {', '.join(sorted(undeclared))}"
    _, problems = type(est).check_param_values(params)
    assert not problems, f"defaults outside their declared range: {'; '.join(problems)}"
    assert est.clone().get_params() == params, "clone() does not reproduce get_params()"
    assert isinstance(est.tags, EstimatorTags), f"tags is {type(est.tags).__name__}, not EstimatorTags"
    look = est.tags.lookahead_samples
    assert isinstance(look, int) and look >= 0, f"lookahead_samples is {look!r}, not a count of samples >= 0"
    assert not (est.tags.causal and look), f"tagged causal with lookahead_samples = {look} (causal means 0)"
    secs = est.tags.lookahead_seconds
    assert isinstance(secs, float) and secs >= 0.0, f"lookahead_seconds is {secs!r}, not a duration >= 0 s"
    assert not (est.tags.causal and secs), f"tagged causal with lookahead_seconds = {secs} (causal means 0)"
    assert isinstance(type(est).tuning, str) and type(est).tuning, "tuning (how the defaults were chosen) is empty"


def _grid_settings(est: Estimator, trial: Trial) -> list[dict[str, object]]:
    """Two settings for ``check_estimate_grid``: the first float parameter whose value × 0.8
    changes ``estimate()`` on ``trial``, and the estimator as is; ``[{}, {}]`` when no float
    parameter changes it (or there is none)."""
    base = est.estimate(trial)
    for k, v in est.get_params().items():
        if type(v) is float and math.isfinite(v) and v != 0.0:
            setting = {k: 0.8 * v}
            if not np.array_equal(est.clone(**setting).estimate(trial), base):
                return [setting, {}]
    return [{}, {}]


def check_estimate_grid(est: Estimator) -> None:
    """``estimate_grid`` over two trials and two settings (one parameter changed, and none)
    gives in row p what ``clone(**settings[p]).estimate()`` gives, so different settings give
    different rows."""
    trials = [motion_trial(mag=True), rotation_trial()]
    settings = _grid_settings(est, trials[0])
    out = est.estimate_grid(trials, settings)
    for tr, q in zip(trials, out, strict=True):
        assert q.shape == (len(settings), tr.n, 4), f"estimate_grid shape {q.shape}"
        as_is = est.estimate(tr)
        singles = [est.clone(**s).estimate(tr) if s else as_is for s in settings]
        if not np.array_equal(singles[0], singles[1]):
            assert not np.array_equal(q[0], q[1]), \
                f"estimate_grid gives one row for the settings {settings} on {tr.name}: per-setting parameters ignored"
        for p, (setting, single) in enumerate(zip(settings, singles, strict=True)):
            d = np.max(np.abs(q[p] - single))
            assert d <= 1e-12, \
                f"estimate_grid row {p} ({setting or 'as is'}) differs from estimate by {d:.2e} on {tr.name}"


def check_causal(est: Estimator) -> None:
    """Causal (or bounded-lookahead) estimators: output k does not depend on samples after
    k + lookahead; a truncated trial gives the same leading output."""
    tr = motion_trial(mag=est.tags.uses_mag)
    full = est.estimate(tr)
    cut = tr.n // 2
    part = tr.replace(**{k: getattr(tr, k)[:cut] for k in ("t", "gyr", "acc", "quat_ref", "eval_mask")},
                      mag=None if tr.mag is None else tr.mag[:cut])
    head = est.estimate(part)
    keep = cut - est.tags.lookahead_for(tr.fs)
    d = np.max(np.abs(head[:keep] - full[:keep]))
    # float32 networks batch differently for different lengths: allow rounding (≈ 0.01°)
    assert d <= CAUSAL_TOL, f"truncating the trial changes earlier outputs by {d:.2e}: not causal as tagged"


def check_mag_required(est: Estimator) -> None:
    """A magnetometer estimator refuses a trial without magnetometer (EstimatorInputError)."""
    try:
        est.estimate(motion_trial(mag=False))
    except EstimatorInputError:
        return
    raise AssertionError("uses_mag is set but a trial without magnetometer was accepted")


@dataclass(frozen=True)
class Check:
    """A conformance check and the estimators it applies to."""

    name: str
    func: Callable[[Estimator], None]
    applies: Callable[[EstimatorTags], bool]
    needs: str = ""   # why it may not apply, for the skip message

    @property
    def doc(self) -> str:
        """The first paragraph of the check's docstring, on one line."""
        para = (self.func.__doc__ or "").strip().split("\n\n")[0]
        return " ".join(line.strip() for line in para.splitlines())


_always = lambda tags: True  # noqa: E731
CHECKS: tuple[Check, ...] = (
    Check("check_output_contract", check_output_contract, _always),
    Check("check_params", check_params, _always),
    Check("check_deterministic", check_deterministic, _always),
    Check("check_input_not_mutated", check_input_not_mutated, _always),
    Check("check_degenerate_samples", check_degenerate_samples, _always),
    Check("check_estimate_grid", check_estimate_grid, _always),
    Check("check_static_tilt", check_static_tilt, _always),
    Check("check_zero_gyro", check_zero_gyro, _always),
    Check("check_rotation_tracked", check_rotation_tracked, _always),
    Check("check_heading_north", check_heading_north, lambda t: t.uses_mag and t.estimates_heading,
          "uses_mag and estimates_heading"),
    Check("check_mag_required", check_mag_required, lambda t: t.uses_mag, "uses_mag"),
    Check("check_causal", check_causal, lambda t: t.causal or t.lookahead_samples > 0 or t.lookahead_seconds > 0,
          "causal or a bounded lookahead"),
)
_BY_NAME = {c.name: c for c in CHECKS}


# -- running ----------------------------------------------------------------------------------
def expected_failures(name: str, cls: type[Estimator] | None = None) -> dict[str, str]:
    """{check name: reason} for estimator ``name`` (class attribute merged over KNOWN_FAILURES)."""
    out = dict(KNOWN_FAILURES.get(name, {}))
    if cls is not None:
        out.update(getattr(cls, "expected_failed_checks", {}) or {})
    unknown = set(out) - set(_BY_NAME)
    if unknown:
        raise ValueError(f"estimator '{name}' declares expected failures of unknown checks: {sorted(unknown)}")
    return out


def make_estimator(name: str) -> Estimator:
    """A fresh estimator with its ``check_params``, fitted on :func:`training_trials` if trainable."""
    from .base import get_estimator
    cls = estimator_class(name)
    est = get_estimator(name, **dict(getattr(cls, "check_params", {}) or {}))
    if est.tags.trainable and hasattr(est, "fit"):
        est.fit(training_trials())
    return est


def checks_for(name: str) -> list[Check]:
    """The checks that apply to estimator ``name`` by the tags of the instance the checks run
    on (imports it; a learned model loads its checkpoint)."""
    tags = make_estimator(name).tags
    return [c for c in CHECKS if c.applies(tags)]


@dataclass(frozen=True)
class CheckResult:
    estimator: str
    check: str
    status: str        # "passed", "failed", "xfailed", "xpassed" (an expected failure passed), "skipped"
    message: str = ""


def run_check(name: str, check: str) -> CheckResult:
    """Run one check on one registered estimator; never raises for a failing check."""
    c = _BY_NAME[check]
    cls = estimator_class(name)
    est = make_estimator(name)
    if not c.applies(est.tags):  # the instance's tags: a checkpoint can change them
        return CheckResult(name, check, "skipped", f"applies to estimators with {c.needs}")
    reason = expected_failures(name, cls).get(check)
    try:
        c.func(est)
    except AssertionError as exc:
        return CheckResult(name, check, "xfailed" if reason else "failed", reason or str(exc))
    return CheckResult(name, check, "xpassed" if reason else "passed", reason or "")


def check_estimator(name: str) -> list[CheckResult]:
    """All checks on one estimator (for ``imubench`` commands and notebooks)."""
    return [run_check(name, c.name) for c in CHECKS]


#: set to 1 to let :func:`parametrize_with_checks` check installed plugins too
CHECK_PLUGINS_ENV = "IMUBENCH_CHECK_PLUGINS"


def default_check_names() -> list[str]:
    """The estimators a test suite checks by default: imubench's own; every registered one
    (entry-point and ``$IMUBENCH_PLUGINS`` plugins too) when ``$IMUBENCH_CHECK_PLUGINS=1``."""
    import os

    from .base import REGISTRY
    if os.environ.get(CHECK_PLUGINS_ENV, "").strip().lower() in ("1", "true", "yes"):
        return list_estimators()
    return REGISTRY.builtin_names()


def parametrize_with_checks(names: Iterable[str] | None = None):
    """A pytest decorator: one case per (estimator, check) with arguments ``name, check``;
    by default for :func:`default_check_names`.

    Nothing is imported at collection (so the cases are the same in every xdist worker and
    torch models load only when their cases run); a check that does not apply to an
    estimator's tags is skipped with the reason. Use :func:`pytest_run_check` as the body."""
    import pytest

    names = list(default_check_names() if names is None else names)
    cases = [pytest.param(n, c.name, id=f"{n}-{c.name}") for n in names for c in CHECKS]
    return pytest.mark.parametrize("name, check", cases)


def pytest_run_check(name: str, check: str) -> None:
    """Body of a pytest case: skip, xfail (strict) or fail as :func:`run_check` says."""
    import pytest

    res = run_check(name, check)
    if res.status == "skipped":
        pytest.skip(res.message)
    if res.status == "xfailed":
        pytest.xfail(res.message)
    if res.status == "xpassed":
        pytest.fail(f"{name} passes {check}, which is declared an expected failure ({res.message}): "
                    f"remove the declaration", pytrace=False)
    if res.status == "failed":
        pytest.fail(f"{name} fails {check}: {res.message}", pytrace=False)
