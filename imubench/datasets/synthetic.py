"""The built-in synthetic dataset: deterministic (seeded) trials with exact ground truth.

Motion: body angular rate ``ω(t)`` (sensor frame) and earth-frame linear acceleration
``a(t)`` are sums of sinusoids, gated by a smooth envelope (initial rest, optional rest
breaks). The true attitude is the exact strapdown product ``q[k] = q[k-1] ⊗ exp(ω(t_k)·dt/2)``,
so integrating the noise-free gyroscope reproduces the reference to rounding error.

Sensor model (the paper's appendix, eqs. gyro/acc model): ``gyr = ω + b_ω + v_ω``,
``acc = Rᵀ(a + g) + b_a + v_a`` (specific force, +9.81 m/s² up at rest), ``mag = Rᵀ m + v_m``
in µT, with white Gaussian noise ``v`` and constant per-trial biases ``b``; some trials add a
magnetic disturbance episode (an extra earth-frame field over an interval).
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from ..core import quat as Q
from ..core.constants import NOMINAL_GRAVITY
from ..core.trial import Trial
from .base import FINGERPRINT_SCHEME, DatasetAdapter, register_dataset

#: Earth's magnetic field in ENU (µT): north component and a downward dip (mid-latitudes).
EARTH_FIELD_ENU = np.array([0.0, 20.0, -44.0])
INITIAL_REST_S = 5.0
SEED = 2023


@dataclass(frozen=True)
class SensorModel:
    """Noise standard deviations per sample and bias magnitudes (per-axis std of the draw)."""

    gyr_noise: float = 0.005       # rad/s
    gyr_bias: float = np.radians(0.3)  # rad/s
    acc_noise: float = 0.03        # m/s²
    acc_bias: float = 0.05         # m/s²
    mag_noise: float = 0.3         # µT


@dataclass(frozen=True)
class TrialSpec:
    """One synthetic trial: motion, rate and duration."""

    name: str
    fs: float
    duration: float
    rate_rms_deg: float            # RMS angular rate per axis during motion, deg/s
    rate_band: tuple[float, float]  # frequency band of the rate sinusoids, Hz
    acc_rms: float                 # RMS linear acceleration per axis during motion, m/s²
    tags: tuple[str, ...]
    breaks: bool = False           # alternate 8 s motion / 4 s rest
    mag_disturbance: float = 0.0   # µT added in the earth frame for part of the trial
    static_tilt_deg: float = 0.0
    sensor: SensorModel = field(default_factory=SensorModel)


SPECS: tuple[TrialSpec, ...] = (
    TrialSpec("static_tilted_100hz", 100.0, 30.0, 0.0, (0.1, 0.5), 0.0, ("static",), static_tilt_deg=30.0),
    TrialSpec("slow_rotation_50hz", 50.0, 60.0, 30.0, (0.05, 0.4), 0.2, ("rotation", "slow")),
    TrialSpec("slow_rotation_100hz", 100.0, 60.0, 30.0, (0.05, 0.4), 0.2, ("rotation", "slow")),
    TrialSpec("slow_rotation_long_286hz", 285.714, 120.0, 30.0, (0.05, 0.4), 0.2, ("rotation", "slow")),
    TrialSpec("fast_rotation_200hz", 200.0, 60.0, 150.0, (0.2, 1.5), 0.5, ("rotation", "fast")),
    TrialSpec("fast_rotation_286hz", 285.714, 60.0, 150.0, (0.2, 1.5), 0.5, ("rotation", "fast")),
    TrialSpec("slow_translation_100hz", 100.0, 60.0, 5.0, (0.05, 0.3), 2.0, ("translation", "slow")),
    TrialSpec("fast_translation_200hz", 200.0, 60.0, 10.0, (0.05, 0.3), 8.0, ("translation", "fast")),
    TrialSpec("combined_100hz", 100.0, 90.0, 60.0, (0.1, 1.0), 3.0, ("combined",)),
    TrialSpec("combined_286hz", 285.714, 90.0, 100.0, (0.1, 1.0), 5.0, ("combined", "fast")),
    TrialSpec("rotation_with_breaks_100hz", 100.0, 60.0, 60.0, (0.1, 1.0), 0.3, ("rotation", "breaks"), breaks=True),
    TrialSpec("combined_with_breaks_200hz", 200.0, 60.0, 80.0, (0.1, 1.0), 4.0, ("combined", "breaks"), breaks=True),
    TrialSpec("mag_disturbance_100hz", 100.0, 60.0, 30.0, (0.05, 0.4), 0.5, ("rotation", "slow", "mag_disturbance"),
              mag_disturbance=40.0),
)


def _envelope(t: np.ndarray, breaks: bool) -> np.ndarray:
    """Smooth 0..1 gate: rest for ``INITIAL_REST_S``, 1 s raised-cosine ramps, optional breaks."""
    ramp = 1.0

    def smooth_step(x):
        x = np.clip(x / ramp, 0.0, 1.0)
        return 0.5 - 0.5 * np.cos(np.pi * x)

    g = smooth_step(t - INITIAL_REST_S)
    if breaks:
        phase = np.mod(t - INITIAL_REST_S, 12.0)
        on = smooth_step(phase) * smooth_step(8.0 - phase)
        g = g * np.where(t >= INITIAL_REST_S, on, 0.0)
    return g


def _sines(rng: np.random.Generator, t: np.ndarray, rms: float, band: tuple[float, float], k: int = 3) -> np.ndarray:
    """(N, 3) sum of ``k`` random sinusoids per axis with the given per-axis RMS."""
    out = np.zeros((len(t), 3))
    for axis in range(3):
        f = rng.uniform(*band, size=k)
        ph = rng.uniform(0, 2 * np.pi, size=k)
        a = rng.uniform(0.5, 1.0, size=k)
        a *= rms * np.sqrt(2.0 / np.sum(a * a))
        out[:, axis] = np.sum(a * np.sin(2 * np.pi * f * t[:, None] + ph), axis=1)
    return out


def generate_trial(spec: TrialSpec, seed: int, noise_free: bool = False) -> Trial:
    """Generate one trial from its spec; the same (spec, seed) always gives the same trial.

    ``noise_free``: the same motion with ideal sensors (no bias, no noise).
    """
    rng = np.random.default_rng(seed)
    n = int(round(spec.duration * spec.fs))
    t = np.arange(n) / spec.fs
    dt = 1.0 / spec.fs
    gate = _envelope(t, spec.breaks)[:, None]
    omega = _sines(rng, t, np.radians(spec.rate_rms_deg), spec.rate_band) * gate
    lin_acc = _sines(rng, t, spec.acc_rms, (0.2, 2.0)) * gate
    if spec.static_tilt_deg:
        axis = rng.normal(size=3)
        axis[2] = 0.0
        q0 = Q.from_axis_angle(axis, np.radians(spec.static_tilt_deg))
    else:
        q0 = Q.normalize(rng.normal(size=4))
        q0 = Q.mul(Q.from_heading(rng.uniform(-np.pi, np.pi)), Q.remove_heading(q0))
        # keep the start within 45° of level so the initial rest is a plausible placement
        axis, ang = Q.to_axis_angle(Q.remove_heading(q0))
        q0 = Q.mul(Q.from_heading(Q.heading(q0)), Q.from_axis_angle(axis, min(ang, np.radians(45))))
    q = Q.integrate_gyro(q0, omega, dt)
    up = np.array([0.0, 0.0, NOMINAL_GRAVITY])
    conj = Q.conj(q)
    acc_true = Q.rotate(conj, lin_acc + up)
    field_enu = np.broadcast_to(EARTH_FIELD_ENU, (n, 3)).copy()
    disturbed = np.zeros(n, bool)
    if spec.mag_disturbance:
        disturbed = (t >= 0.4 * spec.duration) & (t < 0.6 * spec.duration)
        field_enu[disturbed] += spec.mag_disturbance * np.array([1.0, 0.0, 0.3]) / np.hypot(1.0, 0.3)
    mag_true = Q.rotate(conj, field_enu)
    s = SensorModel(0.0, 0.0, 0.0, 0.0, 0.0) if noise_free else spec.sensor
    gyr_bias = rng.normal(scale=s.gyr_bias, size=3)
    acc_bias = rng.normal(scale=s.acc_bias, size=3)
    gyr = omega + gyr_bias + rng.normal(scale=s.gyr_noise, size=(n, 3))
    acc = acc_true + acc_bias + rng.normal(scale=s.acc_noise, size=(n, 3))
    mag = mag_true + rng.normal(scale=s.mag_noise, size=(n, 3))
    meta = {
        "seed": seed,
        "generator": "imubench.datasets.synthetic",
        "gyr_bias_rad_s": gyr_bias.tolist(),
        "acc_bias_m_s2": acc_bias.tolist(),
        "sensor_model": {k: float(v) for k, v in vars(s).items()},
        "mag_disturbed_samples": int(disturbed.sum()),
        "noise_free": noise_free,
    }
    rate_tag = f"{spec.fs:.0f}hz" if spec.fs != 285.714 else "286hz"
    return Trial(
        dataset="synthetic", name=spec.name, t=t, fs=spec.fs, gyr=gyr, acc=acc, mag=mag, quat_ref=q,
        ref_frame="ENU", heading_valid=True, eval_mask=t >= INITIAL_REST_S,
        tags=spec.tags + (rate_tag,), source=f"generated (seed {seed})", meta=meta,
    )


@register_dataset("synthetic")
class SyntheticDataset(DatasetAdapter):
    """Deterministic synthetic trials (static, slow/fast rotation and translation, combined,
    rest breaks, magnetic disturbance) at 50, 100, 200 and 285.714 Hz; exact ground truth."""

    description = "built-in deterministic synthetic trials with exact ground truth"
    requires_data = False

    def trial_names(self) -> list[str]:
        return [s.name for s in SPECS]

    def load_trial(self, name: str) -> Trial:
        for i, spec in enumerate(SPECS):
            if spec.name == name:
                return generate_trial(spec, SEED + i)
        from ..core.names import UnknownNameError
        raise UnknownNameError("synthetic trial", name, self.trial_names())

    def fingerprint(self, name: str) -> str:
        """Hash of the trial's definition, its spec and seed (no generation needed). The
        generator is code: its source belongs to the code version, not to this fingerprint."""
        spec = next((s for s in SPECS if s.name == name), None)
        if spec is None:
            return self.load_trial(name).fingerprint()
        return hashlib.sha256(f"{FINGERPRINT_SCHEME}|{spec!r}|{SEED + SPECS.index(spec)}".encode()).hexdigest()

    def splits(self) -> dict[str, list[str]]:
        names = self.trial_names()
        return {"train": names[::2], "test": names[1::2]}
