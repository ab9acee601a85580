"""RoNIN (Herath, Yan, Furukawa 2020): an Android phone (the "IMU device") carried freely while a
body-mounted Tango phone records the trajectory.

Layout (the released sets): ``<set>/<sequence>/data.hdf5`` + ``info.json`` with ``<set>`` one of
``train_dataset_1``, ``train_dataset_2``, ``seen_subjects_test_set``, ``unseen_subjects_test_set``
and ``<sequence>`` like ``a000_1``. ``data.hdf5`` (the dataset's README): group ``synced`` — the
IMU device's data resampled to 200 Hz: ``time`` (s, IMU device clock), ``gyro`` (rad/s,
``TYPE_GYROSCOPE``), ``acce`` (m/s², ``TYPE_ACCELEROMETER``, specific force), ``magnet`` (µT),
``game_rv``, …; group ``pose``: ``tango_pos``, ``tango_ori`` (the **Tango device**, another body),
``ekf_ori`` (``w, x, y, z``: the IMU device's orientation from on-device sensor fusion).

**There is no independent attitude reference for the IMU device.** ``tango_ori`` describes a
different phone (moving relative to the IMU phone); ``ekf_ori`` is computed from the IMU phone's
own sensors (the README: "should not be used during testing"). imubench uses ``ekf_ori``, as the
paper did, marks every trial ``reference_not_independent`` and says so in ``meta``; treat RoNIN
errors as agreement with the phone's own fusion, not accuracy. ``info.json``'s ``start_frame``
(samples before it are the calibration phase) starts the evaluation mask.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.trial import Trial
from .align import consistency
from .base import DatasetFormatError, register_dataset
from .catalog_adapter import CatalogAdapter
from .cleanup import check_finite, check_time, reference_quaternions
from .readers import as_matrix, read_hdf5_arrays

SETS = ("seen_subjects_test_set", "train_dataset_1", "train_dataset_2", "unseen_subjects_test_set")
NOMINAL_FS = 200.0


@register_dataset("ronin")
class RoNINDataset(CatalogAdapter):
    """RoNIN: Android phone at 200 Hz; reference = the phone's own fusion (not independent)."""

    description = "RoNIN (Herath et al. 2020): phone IMU, 200 Hz; reference is NOT independent (ekf_ori)"

    def _index(self) -> dict[str, dict]:
        idx = {}
        for h5 in sorted(self.path.glob("*/*/data.hdf5")):
            seq, group = h5.parent.name, h5.parts[-3]
            if not seq.startswith("a"):
                continue
            idx[seq] = {"hdf5": h5, "info": h5.with_name("info.json"), "rel": f"{group}/{seq}"}
        return idx

    def trial_files(self, name: str) -> list[Path]:
        e = self._lookup(name)
        return [p for p in (e["hdf5"], e["info"]) if p.is_file()]

    def loader_key(self, name: str) -> str:
        """The ``set/sequence`` path (the paper's loader sorts by it)."""
        return self.index[name]["rel"]

    def load_trial(self, name: str) -> Trial:
        e = self._lookup(name)
        path = e["hdf5"]
        raw = read_hdf5_arrays(path, ["synced/time", "synced/gyro", "synced/acce", "pose/ekf_ori"],
                               optional=["synced/magnet", "pose/tango_ori"])
        t_abs = np.asarray(raw["synced/time"], dtype=np.float64).reshape(-1)
        n = len(t_abs)
        gyr = as_matrix(path, "synced/gyro", raw["synced/gyro"], 3, n)
        acc = as_matrix(path, "synced/acce", raw["synced/acce"], 3, n)
        q_raw = as_matrix(path, "pose/ekf_ori", raw["pose/ekf_ori"], 4, n)
        check_time(path, "synced/time", t_abs)
        check_finite(path, "synced/gyro", gyr)
        check_finite(path, "synced/acce", acc)
        mag = None
        if "synced/magnet" in raw:
            mag = as_matrix(path, "synced/magnet", raw["synced/magnet"], 3, n)
            check_finite(path, "synced/magnet", mag)
        q, qrec = reference_quaternions(path, "pose/ekf_ori", q_raw, zero_is_missing=True)
        info = {}
        if e["info"].is_file():
            try:
                info = json.loads(e["info"].read_text(encoding="utf-8"))
            except (ValueError, UnicodeDecodeError) as exc:
                raise DatasetFormatError(e["info"], "file", f"not valid JSON: {exc}") from None
        start = int(info.get("start_frame", 0) or 0)
        if not 0 <= start < n:
            raise DatasetFormatError(e["info"], "start_frame", f"{start} outside 0..{n - 1}")
        t = t_abs - t_abs[0]
        mask = np.all(np.isfinite(q), axis=1)
        mask[:start] = False
        ref = {"source": "pose/ekf_ori: the IMU phone's own on-device sensor fusion (w, x, y, z)",
               "independent": False,
               "note": ("no independent attitude reference exists for the IMU phone: pose/tango_ori is a second "
                        "device (body-mounted Tango phone); ekf_ori fuses this phone's own sensors"),
               **qrec, "consistency": consistency(t, gyr, acc, q)}
        meta = {**self.base_meta(name, self.trial_files(name)), "reference": ref, "set": e["rel"].split("/")[0],
                "device": info.get("device"), "start_frame": start, "t0_s": float(t_abs[0]),
                "nominal_fs_hz": NOMINAL_FS}
        fs = (n - 1) / float(t[-1])
        return Trial(dataset=self.name, name=name, t=t, fs=fs, gyr=gyr, acc=acc, mag=mag, quat_ref=q,
                     ref_frame="z-up, arbitrary heading", heading_valid=False, eval_mask=mask,
                     tags=("reference_not_independent", e["rel"].split("/")[0]), source=str(path), meta=meta)
