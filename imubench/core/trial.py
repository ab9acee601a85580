"""The normalized trial: one record that every dataset adapter produces.

Units and frames (see ``docs/trial.md``):

- ``t``: (N,) float64, seconds, strictly increasing; ``fs``: nominal sampling rate, Hz.
- ``gyr``: (N, 3) rad/s; ``acc``: (N, 3) m/s², specific force (+9.81 on the up axis at rest);
  ``mag``: (N, 3) µT or ``None``. All three in the sensor frame.
- ``quat_ref``: (N, 4) ``w, x, y, z``, rotation sensor -> reference frame; NaN rows where the
  reference is missing. ``ref_frame``: ``"ENU"`` or ``"z-up, arbitrary heading"``;
  ``heading_valid``: whether the reference heading means anything (an ENU reference).
- ``eval_mask``: (N,) bool, samples that count for metrics.
"""
from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .checks import all_finite, row_norms, row_sq_norms

__all__ = ["Trial", "Sensors", "TrialValidationError", "REF_FRAMES"]

REF_FRAMES = ("ENU", "z-up, arbitrary heading")

#: Plausibility limits used to catch unit mix-ups (documented in docs/trial.md).
GYRO_MAX_RAD_S = 50.0         # ~2865 deg/s: above every MEMS range -> the data is in deg/s
ACC_MEDIAN_NORM_RANGE = (3.0, 30.0)   # m/s²; a median |acc| near 1 means the data is in g
MAG_MEDIAN_NORM_RANGE = (3.0, 1000.0)  # µT; Earth's field is 25–65 µT, a median < 1 means gauss
QUAT_NORM_TOL = 1e-3


class TrialValidationError(ValueError):
    """A trial failed validation; the message names dataset, trial and field."""

    def __init__(self, dataset: str, trial: str, field_name: str, message: str):
        self.dataset, self.trial, self.field = dataset, trial, field_name
        super().__init__(f"{dataset}/{trial}: field '{field_name}': {message}")


@dataclass(frozen=True)
class Sensors:
    """What an estimator may see of a trial: sensor data and timing, never the reference."""

    t: np.ndarray
    fs: float
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray | None
    uniform: bool

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def dt(self) -> np.ndarray:
        """Per-sample period (N,), s: ``dt[k] = t[k] - t[k-1]``, ``dt[0] = 1/fs``."""
        d = np.empty_like(self.t)
        d[0] = 1.0 / self.fs
        d[1:] = np.diff(self.t)
        return d


@dataclass(frozen=True, eq=False)
class Trial:
    """One recording in SI units and imubench frames; validated and read-only after creation."""

    dataset: str
    name: str
    t: np.ndarray
    fs: float
    gyr: np.ndarray
    acc: np.ndarray
    quat_ref: np.ndarray
    mag: np.ndarray | None = None
    ref_frame: str = "ENU"
    heading_valid: bool = True
    eval_mask: np.ndarray | None = None
    tags: tuple[str, ...] = ()
    source: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    uniform: bool = field(init=False)

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen dataclass)
        for key in ("t", "gyr", "acc", "quat_ref"):
            set_(key, self._as_float(key, getattr(self, key)))
        if self.mag is not None:
            set_("mag", self._as_float("mag", self.mag))
        n = self._check_shapes()
        mask = np.ones(n, bool) if self.eval_mask is None else np.array(self.eval_mask, order="C", copy=True)
        if mask.shape != (n,) or mask.dtype != bool:
            self._fail("eval_mask", f"must be a bool array of shape ({n},), got {mask.dtype} {mask.shape}")
        set_("eval_mask", mask)
        set_("tags", tuple(self.tags))
        set_("meta", dict(self.meta))
        dt = self._check_values()
        set_("uniform", bool(n < 2 or np.max(np.abs(dt * self.fs - 1.0)) < 0.05))
        for key in ("t", "gyr", "acc", "quat_ref", "mag", "eval_mask"):
            arr = getattr(self, key)
            if arr is not None:
                arr.setflags(write=False)

    # -- validation -----------------------------------------------------------------
    def _fail(self, field_name: str, message: str) -> None:
        raise TrialValidationError(self.dataset, self.name, field_name, message)

    def _as_float(self, key: str, value: Any) -> np.ndarray:
        try:
            # C order: the compiled estimators read rows; a Fortran-ordered array (h5py/MAT
            # loaders) would be copied again on every estimate() call
            arr = np.array(value, dtype=np.float64, order="C", copy=True)
        except (TypeError, ValueError) as exc:
            self._fail(key, f"not numeric ({exc})")
        return arr

    def _check_shapes(self) -> int:
        if self.t.ndim != 1 or len(self.t) < 2:
            self._fail("t", f"must be 1-D with at least 2 samples, got shape {self.t.shape}")
        n = len(self.t)
        for key, width in (("gyr", 3), ("acc", 3), ("mag", 3), ("quat_ref", 4)):
            arr = getattr(self, key)
            if arr is not None and arr.shape != (n, width):
                self._fail(key, f"expected shape ({n}, {width}), got {arr.shape}")
        if not (np.isfinite(self.fs) and self.fs > 0):
            self._fail("fs", f"must be a positive finite rate in Hz, got {self.fs}")
        if self.ref_frame not in REF_FRAMES:
            self._fail("ref_frame", f"must be one of {REF_FRAMES}, got {self.ref_frame!r}")
        return n

    def _check_values(self) -> np.ndarray:
        """Check the values (one pass per array where they are fine); returns ``diff(t)``."""
        if not all_finite(self.t):
            self._fail("t", "contains non-finite timestamps")
        dt = np.diff(self.t)
        if np.any(dt <= 0):
            k = int(np.argmax(dt <= 0)) + 1
            kind = "duplicate" if dt[k - 1] == 0 else "decreasing"
            self._fail("t", f"not strictly increasing: {kind} timestamp at sample {k} (t={self.t[k]!r})")
        for key in ("gyr", "acc", "mag"):
            arr = getattr(self, key)
            if arr is not None and not all_finite(arr):
                rows = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
                self._fail(key, f"{len(rows)} non-finite samples (first at sample {rows[0]})")
        gmax = float(max(self.gyr.max(), -self.gyr.min()))
        if gmax > GYRO_MAX_RAD_S:
            self._fail("gyr", f"max |gyr| = {gmax:.1f} rad/s is implausible: is the gyroscope in deg/s?")
        acc_norm = float(np.median(row_norms(self.acc)))
        lo, hi = ACC_MEDIAN_NORM_RANGE
        if not lo <= acc_norm <= hi:
            hint = " is the accelerometer in g?" if 0.3 < acc_norm < 3 else ""
            self._fail("acc", f"median |acc| = {acc_norm:.3g} m/s² is implausible for specific force;{hint}")
        if self.mag is not None:
            mag_norm = float(np.median(row_norms(self.mag)))
            lo, hi = MAG_MEDIAN_NORM_RANGE
            if not lo <= mag_norm <= hi:
                hint = " is the magnetometer in gauss?" if mag_norm < lo else ""
                self._fail("mag", f"median |mag| = {mag_norm:.3g} µT is implausible;{hint}")
        q = self.quat_ref
        sq = row_sq_norms(q)                       # NaN in a row with a NaN
        valid = np.isfinite(sq)
        if not valid.all():
            rest = np.isfinite(q[~valid])
            if np.any(rest.any(axis=1) & ~rest.all(axis=1)):
                partial = int((rest.any(axis=1) & ~rest.all(axis=1)).sum())
                self._fail("quat_ref", f"{partial} rows are partly NaN (a row is all NaN or all finite)")
            valid[~valid] = rest.all(axis=1)       # finite rows whose square overflowed: |q| is checked below
        if valid.any():
            with np.errstate(over="ignore"):
                err = np.abs(np.sqrt(sq[valid]) - 1.0)
            if not err.max() <= QUAT_NORM_TOL:
                k = int(np.flatnonzero(valid)[np.argmax(np.where(np.isnan(err), np.inf, err))])
                self._fail("quat_ref", f"not unit quaternions: |q| = {np.linalg.norm(q[k]):.6f} at sample {k}")
        return dt

    def __repr__(self) -> str:
        return (f"Trial({self.key!r}, n={self.n}, fs={self.fs:g} Hz, duration={self.duration:.1f} s, "
                f"mag={'yes' if self.has_mag else 'no'}, ref_frame={self.ref_frame!r})")

    # -- views ------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.t)

    @property
    def duration(self) -> float:
        """Duration, s."""
        return float(self.t[-1] - self.t[0])

    @property
    def has_mag(self) -> bool:
        return self.mag is not None

    @property
    def key(self) -> str:
        """``dataset/name``, unique across datasets."""
        return f"{self.dataset}/{self.name}"

    def fingerprint(self) -> str:
        """SHA-256 of everything estimators and metrics read (arrays and rate)."""
        h = hashlib.sha256()
        for arr in (self.t, self.gyr, self.acc, self.mag, self.quat_ref, self.eval_mask):
            h.update(b"none" if arr is None else np.ascontiguousarray(arr).tobytes())
        h.update(repr(float(self.fs)).encode())
        return h.hexdigest()

    def sensors(self) -> Sensors:
        """The estimator's view: sensor data only (no reference)."""
        return Sensors(t=self.t, fs=self.fs, gyr=self.gyr, acc=self.acc, mag=self.mag, uniform=self.uniform)

    def replace(self, **changes: Any) -> Trial:
        """A validated copy with some fields changed."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}
        fields.update(changes)
        return Trial(**fields)
