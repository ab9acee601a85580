"""RIDI (Yan, Shan, Furukawa 2018): a Lenovo Phab 2 Pro (Google Tango phone) carried in several
placements; the Tango visual-inertial pose of the same phone is the reference.

Layout: ``data_publish_v2/<person>_<placement><k>/processed/data.csv``, written by the authors'
``gen_dataset.py`` (pandas ``to_csv`` with its unnamed index column)::

    ,time,gyro_x,gyro_y,gyro_z,acce_x,…,linacce_x,…,grav_x,…,magnet_x,…,pos_x,pos_y,pos_z,
     ori_w,ori_x,ori_y,ori_z,rv_w,rv_x,rv_y,rv_z

``time`` in ns (Android ``SensorEvent.timestamp``, resampled to the 200 Hz Tango pose times);
``gyro`` rad/s and ``acce`` m/s² (Android: specific force, +9.81 up at rest), ``magnet`` µT (all
zeros when the authors skipped it), all in the Android sensor frame; ``ori`` the Tango pose
``w, x, y, z`` device -> start-of-service frame (z up, heading arbitrary). Tango's device frame
is the Android sensor frame, so no alignment is applied; the rate/gravity agreement is recorded
in ``meta`` (``reference.consistency``). ``rv`` (the Android game rotation vector) is an
on-device estimate and is not used.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..core.trial import Trial
from .align import consistency
from .base import register_dataset
from .catalog_adapter import CatalogAdapter
from .cleanup import check_finite, check_time, drop_duplicate_rows, reference_quaternions
from .readers import read_csv_numeric

COLUMNS = ("time", "gyro_x", "gyro_y", "gyro_z", "acce_x", "acce_y", "acce_z", "ori_w", "ori_x", "ori_y", "ori_z")
MAG = ("magnet_x", "magnet_y", "magnet_z")
NOMINAL_FS = 200.0


def read_ridi_csv(path: Path) -> dict[str, np.ndarray]:
    """The needed columns of a RIDI ``processed/data.csv`` (``magnet`` when present)."""
    with open(path, "rb") as fh:
        head = fh.readline().decode("utf-8", "replace")
    cols = COLUMNS + (MAG if "magnet_x" in head else ())
    # pandas wrote the float64 pose timestamps ("3076113484000.0"): exact below 2**53 ns (104 days of uptime)
    return read_csv_numeric(path, cols, header=True)


@register_dataset("ridi")
class RIDIDataset(CatalogAdapter):
    """RIDI: Tango phone at 200 Hz, Tango VIO orientation reference; trials by folder name."""

    description = "RIDI (Yan et al. 2018): Tango phone, 200 Hz, visual-inertial reference (same device)"

    def _base(self) -> Path:
        sub = self.path / "data_publish_v2"
        return sub if sub.is_dir() else self.path

    def _index(self) -> dict[str, Path]:
        return {p.parts[-3]: p for p in sorted(self._base().glob("*/processed/data.csv"))}

    def loader_key(self, name: str) -> str:
        """The folder name (the paper's loader sorts by it)."""
        return name

    def load_trial(self, name: str) -> Trial:
        path = self._lookup(name)
        c = read_ridi_csv(path)
        ns = c.pop("time")
        t = (ns - ns[0]).astype(np.float64) * 1e-9
        stack = lambda *ks: np.stack([c[k] for k in ks], axis=1)  # noqa: E731
        cols = {"gyr": stack("gyro_x", "gyro_y", "gyro_z"), "acc": stack("acce_x", "acce_y", "acce_z"),
                "q": stack("ori_w", "ori_x", "ori_y", "ori_z")}
        if "magnet_x" in c:
            cols["mag"] = stack(*MAG)
        t, cols, n_dup = drop_duplicate_rows(t, cols)
        check_time(path, "time", t, row_offset=2)
        for key, field in (("gyr", "gyro"), ("acc", "acce"), ("mag", "magnet")):
            if key in cols:
                check_finite(path, field, cols[key], row_offset=2)
        q, qrec = reference_quaternions(path, "ori", cols["q"], zero_is_missing=True, row_offset=2)
        mag = cols.get("mag")
        mag_note = "µT"
        if mag is not None and np.all(mag == 0):
            mag, mag_note = None, "all zeros in the file (not recorded): omitted"
        n = len(t)
        fs = (n - 1) / float(t[-1] - t[0])
        ref = {"source": "Tango visual-inertial pose of the same phone (ori_w..z), device -> start of service",
               "independent": "partly: Tango's VIO fuses the camera with this phone's IMU", **qrec,
               "consistency": consistency(t, cols["gyr"], cols["acc"], q)}
        meta = {**self.base_meta(name, [path]), "reference": ref, "t0_ns": int(ns[0]), "mag_units": mag_note,
                "cleanup": {"exact_duplicate_rows_dropped": n_dup, **c.notes}, "nominal_fs_hz": NOMINAL_FS}
        m = re.match(r"([a-z]+)_([a-z]+?)(\d*)$", name)
        tags = (m.group(1), m.group(2)) if m else ()
        return Trial(dataset=self.name, name=name, t=t, fs=fs, gyr=cols["gyr"], acc=cols["acc"], mag=mag, quat_ref=q,
                     ref_frame="z-up, arbitrary heading", heading_valid=False,
                     eval_mask=np.all(np.isfinite(q), axis=1), tags=tags, source=str(path), meta=meta)
