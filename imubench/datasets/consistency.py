"""Physical consistency of a trial: checks that need no checksum, only physics.

A trial whose numbers are plausible one by one can still be wrong as a whole: a gyroscope in
deg/s that stays below the 50 rad/s plausibility limit, time in ms, a wrong ``sampling_rate``,
a reference quaternion conjugated or in ``x, y, z, w`` order. Each leaves a mark that no
estimator is needed to see:

- ``gyro_flat`` / ``acc_flat`` / ``mag_flat``: an axis that never changes over the whole trial
  (an all-zero or stuck sensor);
- ``gravity_at_rest``: the median specific-force magnitude at rest is not 9.81 m/s²;
- ``sample_rate``: the nominal rate is outside 5–10 000 Hz (time in ms or µs gives 0.1 Hz);
- ``time_gaps``: an interval longer than :data:`GAP_MAX_S` and :data:`GAP_MAX_PERIODS` periods;
- ``acc_spikes`` / ``mag_spikes``: samples far beyond any sensor's range (1e30);
- ``gyro_rate_scale``: the reference's own angular rate, from differences of its quaternions
  over :data:`RATE_WINDOW_S`, is not the gyroscope's magnitude (a factor 57.3: deg/s; 1000:
  time in ms; anything else: a wrong rate or time base);
- ``gyro_rate_direction``: the two rates, both in the sensor frame, do not point the same way (a
  conjugated reference, ``x, y, z, w`` order, swapped or flipped sensor axes);
- ``gravity_direction``: the reference's "up" disagrees with the measured specific force.

:func:`physics_measures` computes the numbers, :func:`physics_findings` turns them into
:class:`Finding` s (thresholds and their margins on the real datasets: docs/datasets.md);
:func:`annotate` records them in ``trial.meta["data_checks"]``. Units and frames as in
:mod:`imubench.core.trial` (s, rad/s, m/s², µT; ``w, x, y, z`` sensor -> reference).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..core import quat as Q
from ..core.constants import NOMINAL_GRAVITY
from ..core.trial import Trial

__all__ = ["Finding", "physics_measures", "physics_findings", "check_physics", "annotate", "blocking_reason",
           "data_warnings"]

#: the median |acc| at rest must lie within this factor of 9.81 m/s²
GRAVITY_TOL = 0.10
#: rest: |gyr| below this (rad/s)
REST_GYR_RAD_S = 0.1
RATE_RANGE_HZ = (5.0, 10_000.0)
GAP_MAX_S = 1.0
GAP_MAX_PERIODS = 50.0
#: |acc| above this (m/s², ~200 g) is beyond every accelerometer's range
ACC_MAX_M_S2 = 2000.0
#: |mag| above this multiple of the median |mag| is beyond a magnetometer's range
MAG_MAX_MEDIANS = 100.0
#: reference and gyroscope rates are compared as mean rates over windows of this length (s)
RATE_WINDOW_S = 0.05
#: windows count as motion when the gyroscope or the reference turns faster than this (rad/s)
MOVING_RAD_S = 0.3
MIN_MOVING_WINDOWS = 20
#: ratio |ω_ref| / |ω_gyr| must lie within [1/RATE_SCALE_TOL, RATE_SCALE_TOL]
RATE_SCALE_TOL = 1.2
#: RMS of ω_ref − ω_gyr over the moving windows relative to the RMS of ω_ref (both in the sensor
#: frame: the adapter aligns them)
RATE_RESIDUAL_MAX = 0.8
#: median angle between the reference's "up" and the measured specific force at rest (deg)
GRAVITY_DIRECTION_MAX_DEG = 25.0


@dataclass(frozen=True)
class Finding:
    """One failed physical check. ``blocks``: "" the trial can still be scored (a warning),
    "all" no estimate on it means anything, "mag" no 9D estimate on it means anything."""

    check: str
    message: str
    blocks: str = ""


def _rest(trial: Trial) -> np.ndarray:
    return np.linalg.norm(trial.gyr, axis=1) < REST_GYR_RAD_S


def _window_rates(trial: Trial) -> tuple[np.ndarray, np.ndarray] | None:
    """Mean angular rates over consecutive windows of ~:data:`RATE_WINDOW_S`: the reference's
    (rotation vector of ``q_i* ⊗ q_j`` over ``t_j − t_i``, body frame) and the gyroscope's
    (mean of its samples), (M, 3) rad/s each; windows with a missing reference dropped."""
    q = trial.quat_ref
    span = max(1, int(round(RATE_WINDOW_S * trial.fs)))
    i = np.arange(0, trial.n - span, span)
    if len(i) < MIN_MOVING_WINDOWS:
        return None
    j = i + span
    ok = np.all(np.isfinite(q[i]), axis=1) & np.all(np.isfinite(q[j]), axis=1)
    i, j = i[ok], j[ok]
    if len(i) < MIN_MOVING_WINDOWS:
        return None
    d = Q.mul(Q.conj(q[i]), q[j])
    d = d * np.where(d[:, :1] < 0, -1.0, 1.0)
    axis, angle = Q.to_axis_angle(d)
    w_ref = axis * (angle / (trial.t[j] - trial.t[i]))[:, None]
    # gyroscope: trapezoid integral over [t_i, t_j] divided by the duration
    dt = np.diff(trial.t)[:, None]
    cum = np.vstack([np.zeros((1, 3)), np.cumsum(0.5 * (trial.gyr[1:] + trial.gyr[:-1]) * dt, axis=0)])
    w_gyr = (cum[j] - cum[i]) / (trial.t[j] - trial.t[i])[:, None]
    return w_ref, w_gyr


def physics_measures(trial: Trial) -> dict[str, Any]:
    """The quantities the checks compare with their limits (NaN where not computable)."""
    nan = float("nan")
    m: dict[str, Any] = {}
    for key in ("gyr", "acc", "mag"):
        arr = getattr(trial, key)
        if arr is not None:
            m[f"{key}_flat_axes"] = "".join("xyz"[a] for a in range(3) if np.ptp(arr[:, a]) == 0)
    rest = _rest(trial)
    acc_norm = np.linalg.norm(trial.acc, axis=1)
    m["rest_samples"] = int(rest.sum())
    m["rest_gravity_m_s2"] = float(np.median(acc_norm[rest])) if rest.sum() >= 10 else nan
    m["fs_hz"] = float(trial.fs)
    dt = np.diff(trial.t)
    k = int(np.argmax(dt))
    m["longest_gap_s"], m["longest_gap_at_s"] = float(dt[k]), float(trial.t[k] - trial.t[0])
    m["longest_gap_periods"] = float(dt[k] / np.median(dt))
    m["acc_max_m_s2"] = float(acc_norm.max())
    if trial.mag is not None:
        mag_norm = np.linalg.norm(trial.mag, axis=1)
        m["mag_max_medians"] = float(mag_norm.max() / max(np.median(mag_norm), 1e-12))
    m.update(rate_ratio=nan, rate_residual=nan, moving_windows=0, gravity_direction_deg=nan)
    rates = _window_rates(trial) if np.any(np.isfinite(trial.quat_ref[:, 0])) else None
    if rates is not None:
        w_ref, w_gyr = rates
        nr, ng = np.linalg.norm(w_ref, axis=1), np.linalg.norm(w_gyr, axis=1)
        moving = (np.maximum(nr, ng) > MOVING_RAD_S) & np.isfinite(nr)
        m["moving_windows"] = int(moving.sum())
        if moving.sum() >= MIN_MOVING_WINDOWS and ng[moving].sum() > 0:
            a, b = w_gyr[moving], w_ref[moving]
            m["rate_ratio"] = float(np.median(nr[moving]) / max(np.median(ng[moving]), 1e-12))
            m["rate_residual"] = float(np.sqrt(np.mean(np.sum((b - a) ** 2, axis=1)) / np.mean(np.sum(b ** 2, axis=1))))
    valid = np.all(np.isfinite(trial.quat_ref), axis=1)
    use = valid & rest if (valid & rest).sum() >= 50 else valid
    if use.sum() >= 10:
        up = Q.rotate(Q.conj(trial.quat_ref[use]), np.array([0.0, 0.0, 1.0]))
        an = trial.acc[use] / np.maximum(acc_norm[use], 1e-12)[:, None]
        m["gravity_direction_deg"] = float(np.degrees(np.median(np.arccos(np.clip(np.sum(up * an, axis=1), -1, 1)))))
    return m


def _scale_hint(ratio: float) -> str:
    """What a ratio |ω_ref| / |ω_gyr| far from 1 most likely means."""
    deg = float(np.degrees(1.0))
    for factor, text in ((1 / deg, "the gyroscope is in deg/s"),
                         (deg, "the gyroscope is 57.3× too small (rad/s converted as if it were deg/s?)"),
                         (1e-3, "time is in ms (or the gyroscope in mrad/s)"), (1e-6, "time is in µs")):
        if abs(np.log(ratio / factor)) < 0.1:
            return text
    return f"the time base or sampling rate is wrong by a factor {ratio:.3g} (a wrong sampling_rate attribute?)"


def physics_findings(trial: Trial, m: dict[str, Any] | None = None) -> list[Finding]:
    """The physical checks that fail on ``trial`` (``m``: its :func:`physics_measures`)."""
    m = physics_measures(trial) if m is None else m
    out: list[Finding] = []
    for key, blocks in (("gyr", "all"), ("acc", "all"), ("mag", "mag")):
        flat = m.get(f"{key}_flat_axes")
        if flat:
            name = {"gyr": "gyroscope", "acc": "accelerometer", "mag": "magnetometer"}[key]
            first = ", ".join(f"{v:g}" for v in getattr(trial, key)[0])
            out.append(Finding(f"{key if key != 'gyr' else 'gyro'}_flat", f"{name} axis {', '.join(flat)} never "
                               f"changes (constant {first}): a flat-lined or missing sensor", blocks))
    g = m["rest_gravity_m_s2"]
    if np.isfinite(g) and abs(g / NOMINAL_GRAVITY - 1) > GRAVITY_TOL:
        out.append(Finding("gravity_at_rest", f"median |acc| at rest = {g:.3g} m/s² over {m['rest_samples']} "
                           f"samples, expected {NOMINAL_GRAVITY} ± {GRAVITY_TOL:.0%} (accelerometer units or scale "
                           "wrong?)", "all"))
    lo, hi = RATE_RANGE_HZ
    if not lo <= m["fs_hz"] <= hi:
        out.append(Finding("sample_rate", f"sampling rate {m['fs_hz']:.4g} Hz is outside {lo:g}–{hi:g} Hz: time in ms "
                           "or µs, or a wrong sampling_rate?", "all"))
    if m["longest_gap_s"] > GAP_MAX_S and m["longest_gap_periods"] > GAP_MAX_PERIODS:
        out.append(Finding("time_gaps", f"a {m['longest_gap_s']:.3g} s gap in the samples at t = "
                           f"{m['longest_gap_at_s']:.1f} s ({m['longest_gap_periods']:.0f} periods): a recording "
                           "interruption that an estimator integrates over as one step; split the trial there",
                           "all"))
    if m["acc_max_m_s2"] > ACC_MAX_M_S2:
        out.append(Finding("acc_spikes", f"max |acc| = {m['acc_max_m_s2']:.3g} m/s², beyond any accelerometer's "
                           f"range ({ACC_MAX_M_S2:g} m/s²): corrupted samples"))
    if m.get("mag_max_medians", 0.0) > MAG_MAX_MEDIANS:
        out.append(Finding("mag_spikes", f"max |mag| = {m['mag_max_medians']:.3g} × its median, beyond a "
                           f"magnetometer's range ({MAG_MAX_MEDIANS:g} ×): corrupted samples"))
    ratio = m["rate_ratio"]
    if np.isfinite(ratio) and not 1 / RATE_SCALE_TOL <= ratio <= RATE_SCALE_TOL:
        out.append(Finding("gyro_rate_scale", f"the reference turns {ratio:.3g} × as fast as the gyroscope says "
                           f"(median over {m['moving_windows']} windows of {RATE_WINDOW_S * 1e3:.0f} ms): "
                           f"{_scale_hint(ratio)}", "all"))
    elif np.isfinite(m["rate_residual"]) and m["rate_residual"] > RATE_RESIDUAL_MAX:
        out.append(Finding("gyro_rate_direction", f"the reference's angular rate does not follow the gyroscope's: "
                           f"RMS difference {m['rate_residual']:.2f} × the reference's RMS rate: reference conjugated "
                           "or in x, y, z, w order, or sensor axes swapped/flipped?", "all"))
    gd = m["gravity_direction_deg"]
    if np.isfinite(gd) and gd > GRAVITY_DIRECTION_MAX_DEG and not any(f.blocks == "all" for f in out):
        out.append(Finding("gravity_direction", f"the reference's 'up' differs from the measured specific force by "
                           f"{gd:.0f}° (median): accelerometer sign/axes or reference frame wrong?", "all"))
    return out


def check_physics(trial: Trial) -> list[Finding]:
    """:func:`physics_findings` of a trial (the plain function other readers call)."""
    return physics_findings(trial)


def annotate(trial: Trial) -> Trial:
    """``trial`` with ``meta["data_checks"] = {"measures", "findings"}`` (findings as dicts)."""
    m = physics_measures(trial)
    found = physics_findings(trial, m)
    return trial.replace(meta={**trial.meta, "data_checks": {"measures": m, "findings": [asdict(f) for f in found]}})


def _findings(trial: Trial) -> list[Finding]:
    checks = trial.meta.get("data_checks")
    if not isinstance(checks, dict):
        return physics_findings(trial)
    return [Finding(**f) for f in checks.get("findings", [])]


def blocking_reason(trial: Trial, uses_mag: bool) -> str | None:
    """Why no estimate on ``trial`` can be scored (by a 9D estimator when ``uses_mag``), or None."""
    bad = [f for f in _findings(trial) if f.blocks == "all" or (f.blocks == "mag" and uses_mag)]
    return "; ".join(f"data check {f.check} failed: {f.message}" for f in bad) or None


def data_warnings(trial: Trial) -> str:
    """The trial's failed checks as one line (``"check: message; …"``; "" when none)."""
    return "; ".join(f"{f.check}: {f.message}" for f in _findings(trial))
