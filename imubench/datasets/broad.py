"""BROAD (Laidig, Caruso, Cereatti, Seel 2021): 39 trials of one myon aktos-t IMU with optical
(OptiTrack) ground truth, published as ``data_hdf5/NN_name.hdf5`` and ``data_mat/NN_name.mat``
(identical content) plus ``trials.json`` (groups).

Per file: ``imu_gyr`` (N, 3) rad/s, ``imu_acc`` (N, 3) m/s², ``imu_mag`` (N, 3) µT, sensor frame;
``opt_quat`` (N, 4) ``w, x, y, z``, IMU -> ENU, NaN rows where markers were lost; ``opt_pos``
(N, 3) m (unused); ``movement`` (N,) bool/uint8, the samples that count for errors;
``sampling_rate`` Hz (285.714; HDF5 root attribute, a (1, 1) variable in .mat). The reference
is already synchronised and aligned to the IMU by the authors: no alignment here.
"""
from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..core.trial import Trial
from .base import DatasetFormatError, register_dataset
from .catalog_adapter import CatalogAdapter, leading_number
from .cleanup import check_finite, reference_quaternions
from .readers import as_matrix, read_hdf5_arrays, read_mat

KEYS = ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement")
FORMATS = ("hdf5", "mat")


@register_dataset("broad")
class BroadDataset(CatalogAdapter):
    """BROAD benchmark: 285.7 Hz, 9D, ENU reference; trials named by file stem."""

    description = "BROAD (Laidig et al. 2021): 39 trials, 285.7 Hz, optical ENU reference"
    #: ``format``: which copy to read when a trial exists as both ("hdf5" or "mat")
    default_options = {"format": "hdf5"}

    def _index(self) -> dict[str, dict[str, Path]]:
        idx: dict[str, dict[str, Path]] = {}
        for fmt, sub, ext in (("hdf5", "data_hdf5", "*.hdf5"), ("mat", "data_mat", "*.mat")):
            for p in sorted((self.path / sub).glob(ext)):
                idx.setdefault(p.stem, {})[fmt] = p
        return idx

    def trial_number(self, name: str) -> int | None:
        return leading_number(name)

    def trial_files(self, name: str) -> list[Path]:
        return [self._file(name, None)[1]]

    def _file(self, name: str, fmt: str | None) -> tuple[str, Path]:
        files = self._lookup(name)
        fmt = fmt or self.options["format"]
        if fmt not in FORMATS:
            raise ValueError(f"broad: format must be one of {FORMATS}, got {fmt!r}")
        if fmt in files:
            return fmt, files[fmt]
        other = next(iter(files))
        return other, files[other]

    def index_files(self) -> list[Path]:
        """``trials.json`` (descriptions and groups), the first found next to the data folders."""
        for cand in (self.path / "trials.json", self.path / "data_hdf5" / "trials.json",
                     self.path / "data_mat" / "trials.json"):
            if cand.is_file():
                return [cand]
        return []

    def groups(self) -> dict[str, dict[str, Any]]:
        """``trials.json`` ({trial: {"description", "groups"}}), searched next to the data folders."""
        for cand in self.index_files():
            try:
                doc = json.loads(cand.read_text(encoding="utf-8"))
            except (ValueError, UnicodeDecodeError) as exc:
                raise DatasetFormatError(cand, "trials", f"not a BROAD trials.json: {exc}") from None
            return _check_groups(cand, doc)
        return {}

    @cached_property
    def _groups(self) -> dict[str, dict[str, Any]]:
        """:meth:`groups`, read once per adapter (as its ``index``) rather than once per trial."""
        return self.groups()

    def read_arrays(self, name: str, fmt: str | None = None) -> tuple[Path, dict[str, np.ndarray], float]:
        """The raw arrays of one trial from the chosen format, shapes checked; and the rate, Hz."""
        fmt, path = self._file(name, fmt)
        if fmt == "hdf5":
            raw = read_hdf5_arrays(path, KEYS, attrs=("sampling_rate",))
            if "@sampling_rate" not in raw:
                raise DatasetFormatError(path, "sampling_rate", "root attribute missing")
            fs_raw = raw.pop("@sampling_rate")
        else:
            raw = read_mat(path, KEYS + ("sampling_rate",))
            fs_raw = raw.pop("sampling_rate")
        try:
            fs = float(np.asarray(fs_raw, dtype=float).reshape(-1)[0])
        except (TypeError, ValueError, IndexError):
            raise DatasetFormatError(path, "sampling_rate", f"not a number: {fs_raw!r}") from None
        if not (np.isfinite(fs) and fs > 0):
            raise DatasetFormatError(path, "sampling_rate", f"must be a positive rate in Hz, got {fs}")
        n = len(np.asarray(raw["imu_gyr"]))
        arrays = {k: as_matrix(path, k, raw[k], 4 if k == "opt_quat" else 3, n) for k in KEYS if k != "movement"}
        mov = np.asarray(raw["movement"]).reshape(-1)
        if mov.shape != (n,):
            raise DatasetFormatError(path, "movement", f"expected {n} values, got {mov.shape}")
        if not (mov.dtype == bool or np.all((mov == 0) | (mov == 1))):
            raise DatasetFormatError(path, "movement", "must be boolean (0/1)")
        arrays["movement"] = mov.astype(bool)
        return path, arrays, fs

    def load_trial(self, name: str, fmt: str | None = None) -> Trial:
        """One trial; ``fmt`` ("hdf5"/"mat") overrides the ``format`` option for this call."""
        path, a, fs = self.read_arrays(name, fmt)
        for key in ("imu_gyr", "imu_acc", "imu_mag"):
            check_finite(path, key, a[key])
        q, qrec = reference_quaternions(path, "opt_quat", a["opt_quat"], zero_is_missing=False)
        info = self._groups.get(name, {})
        groups = [g for g in info.get("groups", []) if g != "all_trials"]
        n = len(q)
        meta = {**self.base_meta(name, [path]), "format": path.suffix.lstrip("."), "reference": {
            "source": "opt_quat (OptiTrack, aligned and synchronised by the BROAD authors)", **qrec},
            "description": info.get("description", ""), "sampling_rate_hz": fs}
        return Trial(dataset=self.name, name=name, t=np.arange(n) / fs, fs=fs, gyr=a["imu_gyr"], acc=a["imu_acc"],
                     mag=a["imu_mag"], quat_ref=q, ref_frame="ENU", heading_valid=True, eval_mask=a["movement"],
                     tags=tuple(groups), source=str(path), meta=meta)


def _check_groups(path: Path, doc: Any) -> dict[str, dict[str, Any]]:
    """``doc["trials"]`` of a parsed trials.json, its shape checked: {trial: {"description": str,
    "groups": [str, ...]}}; else a :class:`DatasetFormatError` naming the trial and field."""
    if not isinstance(doc, dict) or "trials" not in doc:
        kind = type(doc).__name__ if not isinstance(doc, dict) else f"an object with keys {sorted(doc)[:5]}"
        raise DatasetFormatError(path, "trials", f"not a BROAD trials.json: expected an object with a 'trials' "
                                 f"object, got {kind}")
    trials = doc["trials"]
    if not isinstance(trials, dict):
        raise DatasetFormatError(path, "trials", f"expected an object {{trial: {{description, groups}}}}, got a "
                                 f"{type(trials).__name__}")
    for name, info in trials.items():
        if not isinstance(info, dict):
            raise DatasetFormatError(path, f"trials.{name}", f"expected an object with 'description' and 'groups', "
                                     f"got a {type(info).__name__}")
        groups = info.get("groups", [])
        if not isinstance(groups, list) or not all(isinstance(g, str) for g in groups):
            raise DatasetFormatError(path, f"trials.{name}.groups", f"expected a list of group names, got {groups!r}")
        if not isinstance(info.get("description", ""), str):
            raise DatasetFormatError(path, f"trials.{name}.description", "expected a string")
    return trials
