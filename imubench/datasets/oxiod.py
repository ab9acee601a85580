"""OxIOD (Chen et al. 2018): iPhone IMU data with Vicon ground truth, ``<category>/<folder>/syn/``
``imuK.csv`` + ``viK.csv`` (synchronised, one row per 100 Hz sample in both; headerless CSV).

``imuK.csv`` columns (the dataset's readme): Time, attitude roll/pitch/yaw (rad, the phone's own
estimate: not used), rotation_rate x/y/z (rad/s), gravity x/y/z (G), user_acc x/y/z (G),
magnetic_field x/y/z (µT). ``viK.csv``: Time, Header (Vicon frame counter), translation x/y/z (m),
rotation x/y/z/w (scalar **last**), the Vicon object -> Vicon world.

Conversions: Core Motion reports acceleration with gravity pointing down (a phone lying face up
reads gravity_z = −1 G), so specific force = −(gravity + user_acc) · 9.80665 m/s². The Time column
of ``syn/`` files keeps about three significant digits (e.g. ``1.50E+11``), so time is rebuilt as
``k / 100 s``. ``large scale`` (no Vicon) and the Android ``nexus 5`` recordings (other sign
conventions) are not indexed.

The Vicon object frame is not the phone's IMU frame (the marker body is defined independently;
on real files the two differ by ~170–176° about z and ~2° of tilt), so the IMU -> object
rotation is estimated per trial from angular rates (option ``align_body``): rates over 10
samples (0.1 s; one-sample reference rates are dominated by the Vicon's sample noise), a Huber
loss, and a whole-sample lag search of ±25 samples (the ``syn`` pairs are offset by up to
~50 ms); the rate diagnostic ``consistency`` uses the same 10-sample rates. The Vicon world is
z-up with arbitrary heading.

Reference outliers (option ``mask_outliers``): the Vicon quaternions jump for one or a few
samples (up to 180°) where the gyroscope shows nothing;
:func:`~imubench.datasets.align.reference_outliers` finds them by comparing rotation angles
between samples (no alignment needed) and they become reference gaps (NaN, not scored),
counted in ``meta["reference"]["outliers"]``.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..core import quat as Q
from ..core.constants import STANDARD_GRAVITY
from ..core.trial import Trial
from .align import consistency, estimate_body_alignment, reference_outliers
from .base import DatasetFormatError, register_dataset
from .catalog_adapter import CatalogAdapter
from .cleanup import check_finite, reference_quaternions
from .readers import read_csv_numeric

IMU_COLUMNS = ("Time", "roll", "pitch", "yaw", "rotation_rate_x", "rotation_rate_y", "rotation_rate_z",
               "gravity_x", "gravity_y", "gravity_z", "user_acc_x", "user_acc_y", "user_acc_z",
               "magnetic_field_x", "magnetic_field_y", "magnetic_field_z")
VI_COLUMNS = ("Time", "Header", "translation.x", "translation.y", "translation.z",
              "rotation.x", "rotation.y", "rotation.z", "rotation.w")
FS = 100.0
EXCLUDED = ("large scale", "nexus 5", "test")
JUMP_DEG = 5.0        # a reference step this much larger than the gyroscope's starts a jump
MAX_OUTLIER_RUN = 50  # samples (0.5 s) within which the reference must come back
ALIGN = {"span": 10, "robust": True, "max_lag": 25, "min_excitation": 0.01}


def _slug(s: str) -> str:
    return re.sub(r"\s+", "_", s.strip())


def _has_header(path: Path) -> bool:
    with open(path, "rb") as fh:
        first = fh.readline().decode("utf-8", "replace").strip()
    return bool(first) and not re.match(r"^[\s+\-.\deE]+[,;]", first + ",")


@register_dataset("oxiod")
class OxIODDataset(CatalogAdapter):
    """OxIOD: iPhone 100 Hz IMU with Vicon; trials ``<category>_<folder>_imuK``."""

    description = "OxIOD (Chen et al. 2018): smartphone IMU, 100 Hz, Vicon reference"
    default_options = {"align_body": True, "mask_outliers": True}

    def _index(self) -> dict[str, dict]:
        idx = {}
        for imu in sorted(self.path.glob("*/*/syn/imu*.csv")):
            category, folder = imu.parts[-4], imu.parts[-3]
            if category.lower() in EXCLUDED or folder.lower() in EXCLUDED:
                continue
            k = imu.stem[3:]
            vi = imu.with_name(f"vi{k}.csv")
            rel = f"{category}/{folder}/syn/imu{k}"
            idx[f"{_slug(category)}_{_slug(folder)}_imu{k}"] = {"imu": imu, "vi": vi, "rel": rel}
        return idx

    def trial_files(self, name: str) -> list[Path]:
        e = self._lookup(name)
        return [e["imu"], e["vi"]]

    def loader_key(self, name: str) -> str:
        """The relative path ``category/folder/syn/imuK`` (the paper's loader sorts by it)."""
        return self.index[name]["rel"]

    def load_trial(self, name: str) -> Trial:
        e = self._lookup(name)
        imu_p, vi_p = e["imu"], e["vi"]
        imu = read_csv_numeric(imu_p, IMU_COLUMNS, skiprows=int(_has_header(imu_p)))
        vi = read_csv_numeric(vi_p, VI_COLUMNS, skiprows=int(_has_header(vi_p)), allow_nan=VI_COLUMNS[2:])
        n = len(imu["Time"])
        cleanup = {f"imu_{k}": v for k, v in imu.notes.items()} | {f"vi_{k}": v for k, v in vi.notes.items()}
        if len(vi["Time"]) != n:
            raise DatasetFormatError(vi_p, "rows", f"{len(vi['Time'])} rows, but {imu_p.name} has {n}: "
                                     "syn/ files must pair row by row")
        col = lambda d, *ks: np.stack([d[k] for k in ks], axis=1)  # noqa: E731
        gyr = col(imu, "rotation_rate_x", "rotation_rate_y", "rotation_rate_z")
        grav = col(imu, "gravity_x", "gravity_y", "gravity_z")
        user = col(imu, "user_acc_x", "user_acc_y", "user_acc_z")
        mag = col(imu, "magnetic_field_x", "magnetic_field_y", "magnetic_field_z")
        for field, arr in (("rotation_rate", gyr), ("gravity", grav), ("user_acc", user), ("magnetic_field", mag)):
            check_finite(imu_p, field, arr, row_offset=1)
        acc = -(grav + user) * STANDARD_GRAVITY
        q_xyzw = col(vi, "rotation.x", "rotation.y", "rotation.z", "rotation.w")
        q, qrec = reference_quaternions(vi_p, "rotation", q_xyzw[:, [3, 0, 1, 2]], zero_is_missing=True, row_offset=1)
        frames = vi["Header"]
        for p_, d_ in ((imu_p, imu), (vi_p, vi)):
            back = np.diff(d_["Time"]) < 0
            if back.any():
                raise DatasetFormatError(p_, "Time", f"goes backwards at row {int(np.argmax(back)) + 2} "
                                         "(rows out of order?)")
        t = np.arange(n) / FS
        ref = {"source": "Vicon object pose (viK.csv rotation x,y,z,w) -> Vicon world", **qrec,
               "header_steps_not_1": int(np.sum(np.diff(frames) != 1)),
               "consistency_raw": consistency(t, gyr, acc, q, span=ALIGN["span"], max_lag=ALIGN["max_lag"])}
        if self.options["mask_outliers"]:
            bad, ref["outliers"] = reference_outliers(t, gyr, q, jump_deg=JUMP_DEG, max_run=MAX_OUTLIER_RUN)
            q[bad] = np.nan
        if self.options["align_body"]:
            # trolley sessions turn mostly about the vertical: excitation ~0.02 with 0.1 s rates
            qb, rec = estimate_body_alignment(t, gyr, q, **ALIGN)
            if qb is None:
                raise DatasetFormatError(vi_p, "rotation",
                                         f"cannot align the phone to the Vicon object: {rec['skipped']}")
            ref["body_alignment"] = rec
            q = Q.mul(q, qb)
        ref["consistency"] = consistency(t, gyr, acc, q, span=ALIGN["span"], max_lag=ALIGN["max_lag"])
        times = imu["Time"]
        meta = {**self.base_meta(name, [imu_p, vi_p]), "reference": ref, "relative_path": e["rel"],
                "time": (f"rebuilt as k/{FS:g} s: the syn Time column has {len(np.unique(times))} distinct values "
                         f"in {n} rows"),
                "acc": "−(gravity + user_acc) × 9.80665 (Core Motion G, gravity pointing down)", "cleanup": cleanup}
        category = e["rel"].split("/")[0]
        return Trial(dataset=self.name, name=name, t=t, fs=FS, gyr=gyr, acc=acc, mag=mag, quat_ref=q,
                     ref_frame="z-up, arbitrary heading", heading_valid=False,
                     eval_mask=np.all(np.isfinite(q), axis=1), tags=(_slug(category),), source=str(imu_p), meta=meta)
