"""RoNIN (Herath, Yan, Furukawa 2020): an Android phone (the "IMU device") carried freely while a
body-mounted Tango phone records the trajectory.

Layout (the released sets): ``<set>/<sequence>/data.hdf5`` + ``info.json`` with ``<set>`` one of
``train_dataset_1``, ``train_dataset_2``, ``seen_subjects_test_set``, ``unseen_subjects_test_set``
and ``<sequence>`` like ``a000_1``. ``data.hdf5`` (the authors' ``compile_dataset_h5.py``): group
``synced`` — the IMU device's streams resampled to 200 Hz: ``time`` (s, IMU device clock),
``gyro`` / ``gyro_uncalib`` (rad/s, Android's bias-corrected and raw gyroscope), ``acce`` (m/s²,
``TYPE_ACCELEROMETER``, specific force), ``magnet`` (µT), ``game_rv`` and ``rv`` (``w, x, y, z``),
``grav``, ``linacce``; group ``pose``: ``tango_pos``, ``tango_ori`` (the **Tango device**, a
second body) and, for some sequences only, ``ekf_ori``. ``info.json``: ``imu_init_gyro_bias``,
``imu_acce_bias``, ``imu_acce_scale`` (the calibration), ``start_calibration`` (``w, x, y, z``,
IMU device -> Tango device at the start), ``grv_ori_error``, ``ekf_ori_error``,
``gyro_integration_error`` (the authors' end-alignment errors of each orientation source),
``start_frame``, ``device``, ….

Read as the authors' loader (``data_glob_speed.py``) reads it: gyroscope
``gyro_uncalib − imu_init_gyro_bias``, accelerometer ``imu_acce_scale ⊙ (acce − imu_acce_bias)``;
reference ``game_rv`` (the source the authors use at test time), rotated into the Tango frame as
they do: ``tango_ori[0] ⊗ start_calibration ⊗ game_rv[0]* ⊗ game_rv``. Option ``reference =
"ekf_ori"`` takes ``pose/ekf_ori`` instead, rotated the same way (sequences without it then fail
to load; the dataset's README lists it as optional and "should not be used during testing").

**There is no independent attitude reference for the IMU device.** ``game_rv`` is Android's game
rotation vector, a fusion of this phone's own gyroscope and accelerometer; ``ekf_ori`` fuses the
same sensors; ``tango_ori`` describes another device that moves relative to it (it and
``start_calibration`` only fix the constant frame rotation). Every trial is tagged
``reference_not_independent``; RoNIN errors measure agreement with the phone's own fusion.

``start_frame``: the authors cut the samples before it; imubench keeps feeding them to the
estimator (a recursive filter initialises there, as on every other dataset's leading samples)
and scores from ``start_frame`` on, the span the authors evaluate.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core import quat as Q
from ..core.trial import Trial
from .align import consistency
from .base import DatasetFormatError, register_dataset
from .catalog_adapter import CatalogAdapter
from .cleanup import check_finite, check_time, reference_quaternions
from .readers import as_matrix, read_hdf5_arrays, require_file

SETS = ("seen_subjects_test_set", "train_dataset_1", "train_dataset_2", "unseen_subjects_test_set")
NOMINAL_FS = 200.0
SOURCES = {"game_rv": "synced/game_rv", "ekf_ori": "pose/ekf_ori"}
CALIBRATION = ("imu_init_gyro_bias", "imu_acce_bias", "imu_acce_scale", "start_calibration")
ERRORS = ("grv_ori_error", "ekf_ori_error", "gyro_integration_error")


@register_dataset("ronin")
class RoNINDataset(CatalogAdapter):
    """RoNIN: Android phone at 200 Hz; reference = the phone's own fusion (not independent)."""

    description = "RoNIN (Herath et al. 2020): phone IMU, 200 Hz; reference is NOT independent (game_rv)"
    default_options = {"reference": "game_rv"}

    def __init__(self, data_root=None, **options):
        super().__init__(data_root, **options)
        if self.options["reference"] not in SOURCES:
            raise ValueError(f"dataset 'ronin': option reference = {self.options['reference']!r}; "
                             f"valid: {sorted(SOURCES)}")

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
        path, source = e["hdf5"], self.options["reference"]
        info = _read_info(e["info"])
        raw = read_hdf5_arrays(path, ["synced/time", "synced/gyro_uncalib", "synced/acce", "pose/tango_ori",
                                      SOURCES[source]], optional=["synced/magnet"])
        t_abs = np.asarray(raw["synced/time"], dtype=np.float64).reshape(-1)
        n = len(t_abs)
        gyr_raw = as_matrix(path, "synced/gyro_uncalib", raw["synced/gyro_uncalib"], 3, n)
        acc_raw = as_matrix(path, "synced/acce", raw["synced/acce"], 3, n)
        check_time(path, "synced/time", t_abs)
        check_finite(path, "synced/gyro_uncalib", gyr_raw)
        check_finite(path, "synced/acce", acc_raw)
        cal = {k: _vector(e["info"], info, k, 4 if k == "start_calibration" else 3) for k in CALIBRATION}
        gyr = gyr_raw - cal["imu_init_gyro_bias"]
        acc = cal["imu_acce_scale"] * (acc_raw - cal["imu_acce_bias"])
        mag = None
        if "synced/magnet" in raw:
            mag = as_matrix(path, "synced/magnet", raw["synced/magnet"], 3, n)
            check_finite(path, "synced/magnet", mag)
        key = SOURCES[source]
        q_src, qrec = reference_quaternions(path, key, as_matrix(path, key, raw[key], 4, n), zero_is_missing=True)
        tango = as_matrix(path, "pose/tango_ori", raw["pose/tango_ori"], 4)
        tango0, _ = reference_quaternions(path, "pose/tango_ori", tango, zero_is_missing=True)
        first = np.flatnonzero(np.isfinite(q_src[:, 0]))
        if not len(first) or not np.isfinite(tango0[0, 0]):
            raise DatasetFormatError(path, SOURCES[source], "no first orientation to rotate into the Tango frame")
        # the authors' init rotor: IMU device's source frame -> Tango frame, through the start calibration
        rotor = Q.mul(Q.mul(tango0[0], Q.normalize(cal["start_calibration"])), Q.conj(q_src[first[0]]))
        q = Q.mul(rotor[None], q_src)
        start = int(info.get("start_frame", 0) or 0)
        if not 0 <= start < n:
            raise DatasetFormatError(e["info"], "start_frame", f"{start} outside 0..{n - 1}")
        t = t_abs - t_abs[0]
        mask = np.all(np.isfinite(q), axis=1)
        mask[:start] = False
        up = Q.rotate(rotor, np.array([0.0, 0.0, 1.0]))
        kind = "Android game rotation vector" if source == "game_rv" else "EKF"
        ref = {"source": (f"{SOURCES[source]} ({kind}: this "
                          "phone's own gyroscope + accelerometer fusion), rotated into the Tango frame with "
                          "tango_ori[0] and info.json start_calibration, as the authors' loader"),
               "independent": False,
               "note": ("no independent attitude reference exists for the IMU phone: game_rv and ekf_ori fuse this "
                        "phone's own sensors; pose/tango_ori is a second device (body-mounted Tango phone)"),
               **qrec, "ori_errors": {k: info.get(k) for k in ERRORS},
               "frame_rotation_tilt_deg": float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0)))),
               "consistency": consistency(t, gyr, acc, q)}
        meta = {**self.base_meta(name, self.trial_files(name)), "reference": ref, "set": e["rel"].split("/")[0],
                "device": info.get("device"), "start_frame": start, "t0_s": float(t_abs[0]),
                "nominal_fs_hz": NOMINAL_FS,
                "calibration": {"gyr": "synced/gyro_uncalib − imu_init_gyro_bias",
                                "acc": "imu_acce_scale × (synced/acce − imu_acce_bias)",
                                **{k: [float(v) for v in cal[k]] for k in CALIBRATION}}}
        fs = (n - 1) / float(t[-1])
        return Trial(dataset=self.name, name=name, t=t, fs=fs, gyr=gyr, acc=acc, mag=mag, quat_ref=q,
                     ref_frame="z-up, arbitrary heading", heading_valid=False, eval_mask=mask,
                     tags=("reference_not_independent", e["rel"].split("/")[0]), source=str(path), meta=meta)


def _read_info(path: Path) -> dict:
    require_file(path, "RoNIN info.json (it holds the calibration)")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise DatasetFormatError(path, "file", f"not valid JSON: {exc}") from None
    if not isinstance(info, dict):
        raise DatasetFormatError(path, "file", "expected a JSON object")
    return info


def _vector(path: Path, info: dict, key: str, width: int) -> np.ndarray:
    if key not in info:
        raise DatasetFormatError(path, key, "missing (the authors' loader calibrates with it; "
                                 f"found: {', '.join(sorted(info))})")
    try:
        v = np.asarray(info[key], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        v = np.zeros(0)
    if v.shape != (width,) or not np.all(np.isfinite(v)):
        raise DatasetFormatError(path, key, f"expected {width} finite numbers, got {info[key]!r}")
    return v
