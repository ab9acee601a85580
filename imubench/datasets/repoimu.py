"""RepoIMU (Szczęsna et al. 2016): an Xsens MTi on a T-stick (``TStick/TStick_TestNN_*.csv``,
100 Hz, 29 files) and IMUs on a triple pendulum (``Pendulum/Pendulum_TestNN_TrialK_Segment_S.csv``),
with Vicon Nexus reference quaternions.

File layout (``;``-separated; two header rows, which end with ``;``; data rows do not)::

    Time (s);Vicon Orientation;;;;IMU Acceleration;;;IMU Gyroscope;;;IMU Magnetometer;;;
    ;W;X;Y;Z;X;Y;Z;X;Y;Z;X;Y;Z;

Conventions measured on the published files (see docs/datasets.md for the numbers):

- time in s; gyroscope in rad/s (matches the reference's angular rate to ~0.05 rad/s RMS; in
  deg/s it would not); accelerometer in m/s² (median |acc| = 9.81); magnetometer in arbitrary
  units normalised to the local field (|mag| ≈ 1, Xsens "a.u."), converted here to µT with a
  nominal 50 µT (the field strength at Gliwice, Poland; the direction is exact).
- the Vicon quaternion is scalar first and rotates sensor -> reference: its body rate agrees with
  the gyroscope (the conjugate gives 5–10× larger residuals) and its "up" with the accelerometer.
- the reference frame is the sensor's frame at the first sample (``q[0]`` = identity in every
  trial), so heading is arbitrary and "up" is whatever axis was up at the start (≈ z for the
  T-stick, ≈ x for the pendulum). The adapter levels it (rotates the measured up onto +z):
  ``ref_frame = "z-up, arbitrary heading"``.
- the IMU and marker frames differ by a constant ≈ 2.7° (about x) on the T-stick, estimated per
  trial from angular rates and applied (option ``align_body``; the rig's median rotation where a
  trial's motion does not determine it); not on the pendulum, whose motion is about one axis.
- all-zero quaternions (``TStick_Test01_Static``) mean "no reference": NaN rows, not identity.
  Such trials are listed only with the option ``include_static`` (a benchmark needs a reference;
  the paper's tables leave Test 1 out too).
- pendulum files repeat IMU samples (the rows come at ~163 Hz, the IMU updates at ~50 Hz gyro,
  ~26 Hz accelerometer): rows whose IMU values repeat the previous row are dropped, counted in
  ``meta["cleanup"]``, and the trial is tagged ``not_recommended`` as the paper advises.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from ..core import quat as Q
from ..core.trial import Trial
from .align import consistency, estimate_body_alignment, estimate_level
from .base import DatasetFormatError, register_dataset
from .catalog_adapter import CatalogAdapter
from .cleanup import check_finite, check_time, drop_duplicate_rows, reference_quaternions
from .readers import read_csv_numeric

COLUMNS = ("t", "qw", "qx", "qy", "qz", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz")
HEADER_GROUPS = ("Time", "Vicon Orientation", "IMU Acceleration", "IMU Gyroscope", "IMU Magnetometer")
HEADER_AXES = ("", "W", "X", "Y", "Z", "X", "Y", "Z", "X", "Y", "Z", "X", "Y", "Z")
#: nominal local field strength used to turn Xsens a.u. into µT (IGRF total intensity, Gliwice)
MAG_UT_PER_AU = 50.0
#: the gyroscope saturates at about ±7.1–7.4 rad/s on the T-stick (Tests 5, 6, 7, 10): excluded from alignment
GYRO_CLIP_RAD_S = 7.0

#: IMU -> marker rotation of the T-stick rig (rotation vector, deg): the median of the per-trial
#: rate-based estimates over the 23 published trials where the motion determines it. Used for
#: trials whose motion is about one axis only (Test05), where the per-trial estimate is undetermined.
TSTICK_RIG_ROTVEC_DEG = (2.70, -0.12, -0.59)

#: the 29 published T-stick files in sorted order: the paper's "RepoIMU TStick 1–13" counts this
#: list as the authors' loader does (sorted directory listing, Test01_Static = 1).
TSTICK_FILES = ("TStick_Test01_Static",) + tuple(
    f"TStick_Test{t:02d}_Trial{k}" for t, ks in ((2, (1, 2)), (3, (1, 2, 3)), (4, (1, 2, 3)), (5, (1, 2, 3)),
                                                 (6, (1, 2)), (7, (1, 2, 3)), (8, (1, 2, 3)), (9, (1, 2, 3)),
                                                 (10, (1, 2, 3)), (11, (1, 2, 3))) for k in ks)


def read_repoimu_csv(path: Path) -> dict[str, np.ndarray]:
    """The 14 numeric columns of a RepoIMU CSV, after checking both header rows."""
    try:
        with open(path, encoding="utf-8") as fh:
            head = [fh.readline().rstrip("\r\n"), fh.readline().rstrip("\r\n")]
    except UnicodeDecodeError:
        raise DatasetFormatError(path, "file", "not a text file") from None
    except FileNotFoundError:
        from .base import DataNotFoundError
        raise DataNotFoundError(f"RepoIMU file not found: {path}") from None
    groups = [g.strip() for g in head[0].split(";") if g.strip()]
    for want in HEADER_GROUPS:
        if not any(g.startswith(want) for g in groups):
            raise DatasetFormatError(path, want, f"column group missing from the first header row {head[0]!r}")
    axes = [a.strip() for a in head[1].split(";")]
    if tuple(axes[:14]) != HEADER_AXES:
        raise DatasetFormatError(path, "header", f"second header row {head[1]!r} is not ';W;X;Y;Z;X;Y;Z;X;Y;Z;X;Y;Z;'")
    return read_csv_numeric(path, COLUMNS, sep=";", skiprows=2)


@register_dataset("repoimu")
class RepoIMUDataset(CatalogAdapter):
    """RepoIMU T-stick (100 Hz) and pendulum trials; trials named by file stem."""

    description = "RepoIMU (Szczęsna et al. 2016): T-stick 100 Hz and pendulum, Vicon reference"
    #: ``align_body``: estimate and apply the IMU -> marker rotation (T-stick only);
    #: ``level``: rotate the reference frame so that measured gravity is +z;
    #: ``include_static``: list the static trials (no reference; sensor checks only).
    default_options = {"align_body": True, "level": True, "include_static": False}

    def _index(self) -> dict[str, Path]:
        idx = {}
        for sub in ("TStick", "Pendulum"):
            for p in sorted((self.path / sub).glob(f"{sub}_*.csv")):
                if "_Static" in p.stem and not self.options["include_static"]:
                    continue
                idx[p.stem] = p
        return idx

    def trial_number(self, name: str) -> int | None:
        """Position in the published T-stick list (1–29); pendulum trials have none."""
        return TSTICK_FILES.index(name) + 1 if name in TSTICK_FILES else None

    def load_trial(self, name: str) -> Trial:
        path = self._lookup(name)
        c = read_repoimu_csv(path)
        pendulum = name.startswith("Pendulum")
        t = c["t"]
        q_raw = np.stack([c["qw"], c["qx"], c["qy"], c["qz"]], axis=1)
        acc = np.stack([c["ax"], c["ay"], c["az"]], axis=1)
        gyr = np.stack([c["gx"], c["gy"], c["gz"]], axis=1)
        mag = np.stack([c["mx"], c["my"], c["mz"]], axis=1)
        cleanup: dict[str, Any] = {"rows_raw": len(t), **c.notes}
        cols = {"q": q_raw, "acc": acc, "gyr": gyr, "mag": mag}
        t, cols, n_dup = drop_duplicate_rows(t, cols)
        cleanup["exact_duplicate_rows_dropped"] = n_dup
        info = parse_name(name)
        tags: list[str] = ["pendulum" if pendulum else "tstick"] + ([f"test{info['test']:02d}"] if info else [])
        if pendulum and not self.options["level"]:
            raise ValueError(f"repoimu/{name}: level=False would leave the pendulum's reference x-up (its frame is the "
                             "first sample's sensor frame); only a levelled reference is a z-up frame")
        if pendulum:
            cols, t, rec = _drop_repeated_imu_rows(t, cols)
            cleanup.update(rec)
            tags.append("not_recommended")
        check_time(path, "Time (s)", t, row_offset=3)
        for key, field in (("acc", "IMU Acceleration"), ("gyr", "IMU Gyroscope"), ("mag", "IMU Magnetometer")):
            check_finite(path, field, cols[key], row_offset=3)
        q, qrec = reference_quaternions(path, "Vicon Orientation", cols["q"], zero_is_missing=True, row_offset=3)
        acc, gyr = cols["acc"], cols["gyr"]
        n = len(t)
        dur = float(t[-1] - t[0])
        fs = 100.0 if not pendulum else (n - 1) / dur
        ref: dict[str, Any] = {"source": "Vicon Nexus quaternion, scalar first, sensor -> reference", **qrec}
        has_ref = bool(np.any(np.isfinite(q[:, 0])))
        if not has_ref:
            tags.append("no_reference")
        ref["consistency_raw"] = consistency(t, gyr, acc, q) if has_ref else {}
        if has_ref and self.options["align_body"] and not pendulum:
            qb, rec = estimate_body_alignment(t, gyr, q, clip_level=GYRO_CLIP_RAD_S)
            if qb is None:
                rv = np.radians(TSTICK_RIG_ROTVEC_DEG)
                qb = Q.exp_rotvec(rv)
                rec.update(source="rig constant (per-trial estimate undetermined)",
                           rotvec_deg=list(TSTICK_RIG_ROTVEC_DEG),
                           angle_deg=float(np.degrees(np.linalg.norm(rv))))
            else:
                rec["source"] = "this trial's angular rates"
            ref["body_alignment"] = rec
            q = Q.mul(q, qb)
        if has_ref and self.options["level"]:
            qa, rec = estimate_level(q, acc, gyr)
            ref["levelling"] = rec
            if qa is not None:
                q = Q.mul(qa, q)
        if has_ref:
            ref["consistency"] = consistency(t, gyr, acc, q)
        meta = {**self.base_meta(name, [path]), "reference": ref, "cleanup": cleanup,
                "mag_units": f"Xsens a.u. (|mag| ≈ 1 = local field) × {MAG_UT_PER_AU} µT (nominal)"}
        if pendulum:
            meta["note"] = ("duplicated IMU samples (IMU ~50 Hz gyro / ~26 Hz acc in ~163 Hz rows); "
                            "the paper advises against using it for training or evaluation")
        return Trial(dataset=self.name, name=name, t=t, fs=fs, gyr=gyr, acc=acc, mag=cols["mag"] * MAG_UT_PER_AU,
                     quat_ref=q, ref_frame="z-up, arbitrary heading", heading_valid=False,
                     eval_mask=np.all(np.isfinite(q), axis=1), tags=tuple(tags),
                     source=str(path), meta=meta)


def _drop_repeated_imu_rows(t, cols):
    """Pendulum: keep rows whose acc/gyr/mag differ from the previous row (new IMU data)."""
    imu = np.concatenate([cols["acc"], cols["gyr"], cols["mag"]], axis=1)
    keep = np.r_[True, np.any(imu[1:] != imu[:-1], axis=1)]
    dur = float(t[-1] - t[0]) if len(t) > 1 else float("nan")

    def rate(arr):
        changed = 1 + int(np.sum(np.any(arr[1:] != arr[:-1], axis=1)))
        return round(changed / dur, 2) if dur > 0 else float("nan")

    rec = {"repeated_imu_rows_dropped": int((~keep).sum()), "rows_kept": int(keep.sum()),
           "rate_rows_hz": round((len(t) - 1) / dur, 2) if dur > 0 else float("nan"),
           "rate_kept_hz": round((int(keep.sum()) - 1) / dur, 2) if dur > 0 else float("nan"),
           "rate_acc_hz": rate(cols["acc"]), "rate_gyr_hz": rate(cols["gyr"]), "rate_mag_hz": rate(cols["mag"])}
    return {k: v[keep] for k, v in cols.items()}, t[keep], rec


def parse_name(name: str) -> dict[str, Any]:
    """``TStick_Test05_Trial3`` -> {"kind": "TStick", "test": 5, "trial": 3}; static trial has trial None."""
    m = re.match(r"(TStick|Pendulum)_Test(\d+)\w*?_(?:Trial(\d+)|Static)", name)
    if not m:
        return {}
    return {"kind": m.group(1), "test": int(m.group(2)), "trial": int(m.group(3)) if m.group(3) else None}
