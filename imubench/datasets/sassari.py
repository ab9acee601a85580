"""Sassari (Caruso et al. 2021): six MIMUs on one board — two Xsens MTx (XS1, XS2), two APDM
Opal (AP1, AP2), two Shimmer3 (SH1, SH2) — moved by hand at three speeds, with an 8-marker Vicon
cluster on the board. One MATLAB file per speed: ``slow_v4.mat``, ``medium_v4.mat``,
``fast_v4.mat``; 100 Hz, all streams synchronised. The authors' repository calls this release
**v5** (tag ``v5`` = commit ``a201124…``); its files are named ``*_v4.mat``.

Per file (the dataset's readme): variables ``XS1 … SH2`` (N, 14): column 1 time or packet
counter, 2–4 accelerometer (m/s²), 5–7 gyroscope (rad/s), 8–10 magnetometer (a.u.), 11–14 the
vendor's own orientation; ``Qs`` (N, 4) ``q0, qx, qy, qz``, the marker cluster's orientation
(SVD of the marker positions) -> lab frame; ``wVicon`` its angular velocity, provided so users
can align each MIMU's local frame to the cluster frame (Chardonnens et al. 2012). The readme
defines ``indz``, ``indx``, ``indy``, ``indarb``: the time windows of the first, second and third
single-axis rotation and of the 3D rotation, read as MATLAB sample indices (1-based; the window
runs from the smallest to the largest index given).

One trial per (file, unit): ``fast_v4_AP1`` (the paper writes ``fast_v4/AP1``); its
``meta["segments"]`` holds the four windows. With option ``segments`` the index also lists one
trial per window, ``fast_v4_AP1_indz`` …: the whole recording (the estimator runs from the
start, as on the full trial) scored only inside that window, tagged with the window's name.
Time is rebuilt as ``k / 100 s`` (column 1 may be a packet counter). The MIMU frames are not the
cluster frame: the constant IMU -> cluster rotation is estimated per unit from angular rates
(option ``align_body``) and recorded in ``meta``. The lab frame is taken as z-up with arbitrary
heading.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core import quat as Q
from ..core.trial import Trial
from .align import consistency, estimate_body_alignment
from .base import DatasetFormatError, register_dataset
from .catalog_adapter import CatalogAdapter
from .cleanup import check_finite, magnetometer_ut, reference_quaternions
from .readers import as_matrix, read_mat

UNITS = ("AP1", "AP2", "SH1", "SH2", "XS1", "XS2")  # the order of the authors' loader
VENDORS = {"AP": "APDM Opal", "SH": "Shimmer3", "XS": "Xsens MTx"}
FS = 100.0
#: nominal local field for a.u. magnetometers (IGRF total intensity, Sassari, Italy)
FIELD_UT = 45.0
SEGMENTS = {"indz": "first single-axis rotation", "indx": "second single-axis rotation",
            "indy": "third single-axis rotation", "indarb": "3D rotation"}


@register_dataset("sassari")
class SassariDataset(CatalogAdapter):
    """Sassari MIMU/optical dataset: 3 speeds × 6 units, 100 Hz, Vicon cluster reference."""

    description = "Sassari (Caruso et al. 2021): 6 MIMUs × 3 speeds, 100 Hz, Vicon reference"
    default_options = {"align_body": True, "segments": False}

    def _files(self) -> list[Path]:
        return sorted(p for p in self.path.glob("*.mat") if p.stem.split("_")[0] in ("slow", "medium", "fast"))

    def _index(self) -> dict[str, tuple[Path, str, str | None]]:
        """{trial name: (file, unit, segment or None)}."""
        idx: dict[str, tuple[Path, str, str | None]] = {}
        for p in self._files():
            for u in UNITS:
                idx[f"{p.stem}_{u}"] = (p, u, None)
                if self.options["segments"]:
                    idx.update({f"{p.stem}_{u}_{seg}": (p, u, seg) for seg in SEGMENTS})
        return idx

    def trial_files(self, name: str) -> list[Path]:
        return [self._lookup(name)[0]]

    def trial_number(self, name: str) -> int | None:
        """Position in sorted(file stems) × (AP1, AP2, SH1, SH2, XS1, XS2), as the paper's code; a
        segment trial has its recording's number (so it falls in the same split)."""
        stems = sorted(p.stem for p in self._files())
        for seg in SEGMENTS:
            if name.endswith("_" + seg):
                name = name[:-len(seg) - 1]
        stem, _, unit = name.rpartition("_")
        if stem not in stems or unit not in UNITS:
            return None
        return stems.index(stem) * len(UNITS) + UNITS.index(unit) + 1

    def load_trial(self, name: str) -> Trial:
        path, unit, segment = self._lookup(name)
        raw = read_mat(path, [unit, "Qs"] + ([segment] if segment else []), optional=["wVicon", *SEGMENTS])
        data = as_matrix(path, unit, raw[unit], 14)
        n = len(data)
        qs = as_matrix(path, "Qs", raw["Qs"], 4, n)
        acc, gyr, mag = data[:, 1:4], data[:, 4:7], data[:, 7:10]
        for field, arr in (("acc (columns 2-4)", acc), ("gyr (columns 5-7)", gyr), ("mag (columns 8-10)", mag)):
            check_finite(path, f"{unit} {field}", arr)
        q, qrec = reference_quaternions(path, "Qs", qs, zero_is_missing=True)
        t = np.arange(n) / FS
        ref = {"source": "Qs: Vicon marker-cluster orientation (SVD), q0 first, cluster -> lab", **qrec,
               "consistency_raw": consistency(t, gyr, acc, q)}
        if self.options["align_body"]:
            qb, rec = estimate_body_alignment(t, gyr, q)
            if qb is None:
                raise DatasetFormatError(path, unit, f"cannot align the unit to the marker cluster: {rec['skipped']}")
            ref["body_alignment"] = rec
            q = Q.mul(q, qb)
        ref["consistency"] = consistency(t, gyr, acc, q)
        mag_ut, mag_note = magnetometer_ut(mag, FIELD_UT)
        segments = {}
        for key, what in SEGMENTS.items():
            if key in raw:
                try:
                    segments[key] = {"window": what, **segment_window(path, key, raw[key], n)}
                except DatasetFormatError as exc:
                    if key == segment:
                        raise
                    segments[key] = {"window": what, "error": str(exc)}
        meta = {**self.base_meta(name, [path]), "unit": unit, "vendor": VENDORS[unit[:2]], "reference": ref,
                "mag_units": mag_note, "time": f"rebuilt as k/{FS:g} s (column 1 is a time or packet counter)",
                "segments": segments}
        mask = np.all(np.isfinite(q), axis=1)
        tags = (path.stem.split("_")[0], unit[:2].lower(), unit)
        if segment:
            inside = np.zeros(n, bool)
            inside[segments[segment]["start"]:segments[segment]["stop"]] = True
            mask &= inside
            tags += ("segment", segment)
            meta["segment"] = segment
        return Trial(dataset=self.name, name=name, t=t, fs=FS, gyr=gyr, acc=acc, mag=mag_ut, quat_ref=q,
                     ref_frame="z-up, arbitrary heading", heading_valid=False, eval_mask=mask, tags=tags,
                     source=str(path), meta=meta)


def segment_window(path: Path, key: str, value, n: int) -> dict:
    """A window variable (MATLAB sample indices, 1-based: ``[first, last]`` or every index) as
    ``{"start", "stop"}`` (0-based, stop exclusive), ``{"t_start_s", "t_stop_s"}`` and ``{"samples_listed"}``."""
    arr = np.asarray(value, dtype=float).reshape(-1) if np.size(value) else np.zeros(0)
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise DatasetFormatError(path, key, "empty or non-finite: no window")
    if np.any(arr != np.round(arr)) or arr.min() < 1 or arr.max() > n:
        raise DatasetFormatError(path, key, f"not sample indices 1..{n} (values {arr.min():g} .. {arr.max():g})")
    start, stop = int(arr.min()) - 1, int(arr.max())
    return {"start": start, "stop": stop, "t_start_s": start / FS, "t_stop_s": stop / FS,
            "samples_listed": int(arr.size)}
