"""The generic ``table`` adapter: a user's recordings, one file per trial, described by a catalogue
entry instead of code (see docs/your-data.md)::

    [datasets.mine]
    adapter = "table"
    path = "recordings"                  # relative to the catalogue file
    [datasets.mine.options]
    files = "*.csv"                      # glob under path; trial name = file stem
    time = { column = "t", unit = "ms" } # or fs = 100.0
    acc = { columns = ["ax", "ay", "az"], unit = "g" }
    gyr = { columns = ["gx", "gy", "gz"], unit = "deg/s" }
    mag = { columns = ["mx", "my", "mz"], unit = "uT" }                  # optional
    quat = { columns = ["qx", "qy", "qz", "qw"], order = "xyzw",
             direction = "sensor_to_earth", frame = "ENU" }               # optional
    mask = { column = "moving" }         # optional: nonzero rows are scored
    axes = ["y", "x", "-z"]              # optional: imubench x, y, z = these file axes
    fill = "drop"                        # optional: drop rows with missing sensor cells

Formats: csv, tsv (a header row names the columns), parquet, hdf5 (columns = dataset paths),
mat (variables), npz (arrays); for the last three ``columns`` may name one (N, 3) array
((N, 4) for ``quat``). Units are converted to the trial's: s, m/s², rad/s, µT. The reference
becomes ``w, x, y, z``, sensor -> ENU (``frame = "z-up"``/``"z-down"``: sensor -> a z-up frame
of arbitrary heading, heading metrics n/a); a row with an empty or NaN reference cell is a gap (not
scored). Without ``quat`` the trial has no reference (sensor checks only, scores n/a).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..core import quat as Q
from ..core.constants import STANDARD_GRAVITY
from ..core.errors import UsageError
from ..core.trial import Trial
from .base import DatasetFormatError, register_dataset
from .catalog_adapter import CatalogAdapter
from .cleanup import check_time, reference_quaternions
from .readers import read_hdf5_arrays, read_mat, require_file

__all__ = ["TableDataset", "FORMATS", "UNITS"]

FORMATS = ("csv", "tsv", "parquet", "hdf5", "mat", "npz")
SUFFIX_FORMAT = {".csv": "csv", ".tsv": "tsv", ".tab": "tsv", ".parquet": "parquet", ".pq": "parquet",
                 ".h5": "hdf5", ".hdf5": "hdf5", ".hdf": "hdf5", ".mat": "mat", ".npz": "npz"}
#: the Earth-field magnitude a magnetometer in arbitrary units (|mag| ≈ 1) is scaled to, µT
#: (direction exact, magnitude nominal: the estimators use the direction)
AU_FIELD_UT = 50.0
#: unit -> factor to the trial's unit (s, m/s², rad/s, µT)
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9},
    "acc": {"m/s2": 1.0, "g": STANDARD_GRAVITY},
    "gyr": {"rad/s": 1.0, "deg/s": np.pi / 180.0},
    "mag": {"uT": 1.0, "nT": 1e-3, "G": 100.0, "au": AU_FIELD_UT},
}
ORDERS = ("wxyz", "xyzw")
DIRECTIONS = ("sensor_to_earth", "earth_to_sensor")
#: the reference's world frame: ENU and NED have a real north (heading scored); ``z-up`` and
#: ``z-down`` are a vertical axis with an arbitrary heading (a motion-capture room's world frame):
#: inclination and heading-aligned metrics are scored, heading metrics are n/a
FRAMES = ("ENU", "NED", "z-up", "z-down")
#: frames whose heading is arbitrary -> the trial's ``ref_frame``
ARBITRARY_HEADING = {"z-up": "z-up, arbitrary heading", "z-down": "z-up, arbitrary heading"}
FILLS = ("error", "drop")
#: sensor -> ENU from sensor -> NED: 180° about (x + y)/√2 (x_ENU = y_NED, y_ENU = x_NED, z_ENU = -z_NED);
#: the same turn makes a z-down world frame z-up (its heading stays arbitrary)
Q_ENU_NED = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])


def _axes_matrix(axes: list[str]) -> np.ndarray:
    """``["y", "x", "-z"]`` -> the 3×3 matrix M with ``new = M @ old`` (a proper rotation)."""
    M = np.zeros((3, 3))
    for i, a in enumerate(axes):
        text = str(a).strip().lower()
        sign = -1.0 if text.startswith("-") else 1.0
        axis = text.lstrip("+-")
        if axis not in ("x", "y", "z"):
            raise ValueError(f"axes: {a!r} is not one of x, y, z, -x, -y, -z")
        M[i, "xyz".index(axis)] = sign
    if not np.allclose(np.abs(M).sum(axis=0), 1):
        raise ValueError(f"axes {axes}: each of x, y, z must appear once")
    if np.linalg.det(M) < 0:
        raise ValueError(f"axes {axes}: a mirror image (left-handed frame); flip the sign of one axis")
    return M


@register_dataset("table")
class TableDataset(CatalogAdapter):
    """Recordings in tables, one file per trial, columns and units named by the catalogue entry."""

    description = "table: your recordings (one file per trial), columns and units from the catalogue"
    catalogue_only = True
    default_options: dict[str, Any] = {"files": "*.csv", "format": None, "delimiter": None, "time": None,
                                       "fs": None, "acc": None, "gyr": None, "mag": None, "quat": None,
                                       "mask": None, "axes": None, "fill": "error"}

    def __init__(self, data_root=None, **options):
        super().__init__(data_root, **options)
        try:
            self._check_options()
        except ValueError as exc:
            raise UsageError(f"{self.catalogue_file} [datasets.{self.name}.options]: {exc}") from None

    # -- the entry --------------------------------------------------------------------------
    def _check_options(self) -> None:
        o = self.options
        if o["format"] is not None and o["format"] not in FORMATS:
            raise ValueError(f"format = {o['format']!r}; valid: {', '.join(FORMATS)}")
        if (o["time"] is None) == (o["fs"] is None):
            raise ValueError("give exactly one of time = { column, unit } and fs = RATE_HZ")
        if o["time"] is not None:
            self._spec("time", 1, column=True)
        elif not (isinstance(o["fs"], (int, float)) and o["fs"] > 0):
            raise ValueError(f"fs = {o['fs']!r}: expected a positive rate in Hz")
        for key in ("acc", "gyr"):
            if o[key] is None:
                raise ValueError(f"{key} = {{ columns = [X, Y, Z], unit = ... }} is required")
            self._spec(key, 3)
        if o["mag"] is not None:
            self._spec("mag", 3)
        if o["quat"] is not None:
            spec = self._spec("quat", 4, units=False)
            for field, valid, default in (("order", ORDERS, "wxyz"), ("direction", DIRECTIONS, "sensor_to_earth"),
                                          ("frame", FRAMES, "ENU")):
                if spec.get(field, default) not in valid:
                    raise ValueError(f"quat.{field} = {spec.get(field)!r}; valid: {', '.join(valid)}")
        if o["mask"] is not None:
            self._spec("mask", 1, column=True, units=False)
        if o["axes"] is not None:
            if not (isinstance(o["axes"], list) and len(o["axes"]) == 3):
                raise ValueError(f"axes = {o['axes']!r}: expected three of x, y, z with signs, "
                                 f"e.g. [\"y\", \"x\", \"-z\"]")
            _axes_matrix(o["axes"])
        if o["fill"] not in FILLS:
            raise ValueError(f"fill = {o['fill']!r}; valid: {', '.join(FILLS)}")

    def _spec(self, key: str, width: int, column: bool = False, units: bool = True) -> dict[str, Any]:
        spec = self.options[key]
        field = "column" if column else "columns"
        if not isinstance(spec, dict) or field not in spec:
            raise ValueError(f"{key} = {spec!r}: expected a table with '{field}'")
        allowed = {field, "unit"} if units else {field, "order", "direction", "frame"}
        extra = sorted(set(spec) - allowed)
        if extra:
            raise ValueError(f"{key}: unknown key(s) {extra}; valid: {sorted(allowed)}")
        cols = spec[field]
        if column:
            if not isinstance(cols, str):
                raise ValueError(f"{key}.column = {cols!r}: expected one column name")
        else:
            names = [cols] if isinstance(cols, str) else cols
            if not (isinstance(names, list) and len(names) in (1, width) and all(isinstance(c, str) for c in names)):
                raise ValueError(f"{key}.columns = {cols!r}: expected {width} column names (or one name of an "
                                 f"(N, {width}) array in hdf5/mat/npz files)")
        if units:
            valid = UNITS[key]
            if spec.get("unit") not in valid:
                raise ValueError(f"{key}.unit = {spec.get('unit')!r}; valid: {', '.join(valid)}")
        return spec

    def _columns(self, key: str) -> list[str]:
        spec = self.options[key]
        if "column" in spec:
            return [spec["column"]]
        return [spec["columns"]] if isinstance(spec["columns"], str) else list(spec["columns"])

    # -- index ------------------------------------------------------------------------------
    def _index(self) -> dict[str, Path]:
        idx: dict[str, Path] = {}
        for p in sorted(self.path.glob(self.options["files"])):
            if not p.is_file():
                continue
            if p.stem in idx:
                raise DatasetFormatError(p, "files", f"two files make trial '{p.stem}': {idx[p.stem]} and {p}")
            idx[p.stem] = p
        return idx

    def format_of(self, path: Path) -> str:
        """The file format: the ``format`` option, else from the suffix."""
        fmt = self.options["format"] or SUFFIX_FORMAT.get(path.suffix.lower())
        if fmt is None:
            raise DatasetFormatError(path, "format", f"cannot tell the format from the suffix '{path.suffix}'; "
                                     f"set format = one of {', '.join(FORMATS)}")
        return fmt

    # -- reading ----------------------------------------------------------------------------
    def _wanted(self) -> dict[str, list[str]]:
        keys = [k for k in ("time", "acc", "gyr", "mag", "quat", "mask") if self.options[k] is not None]
        return {k: self._columns(k) for k in keys}

    def read_columns(self, path: Path) -> tuple[dict[str, np.ndarray], int]:
        """``{key: (N, width) float64}`` for time, acc, gyr, mag, quat, mask as configured, and the
        line of the first data row in the file (1 for binary formats: rows are then counted from 1)."""
        fmt = self.format_of(path)
        require_file(path, f"dataset '{self.name}'")
        wanted = self._wanted()
        names = list(dict.fromkeys(c for cols in wanted.values() for c in cols))
        if fmt in ("csv", "tsv", "parquet"):
            raw, first = self._read_frame(path, fmt, names), 2
        elif fmt == "hdf5":
            raw, first = read_hdf5_arrays(path, names), 1
        elif fmt == "mat":
            raw, first = read_mat(path, names), 1
        else:
            raw, first = self._read_npz(path, names), 1
        out = {}
        for key, cols in wanted.items():
            width = {"time": 1, "mask": 1, "quat": 4}.get(key, 3)
            out[key] = self._matrix(path, key, cols, raw, width)
        n = {len(v) for v in out.values()}
        if len(n) > 1:
            lengths = ", ".join(f"{k}: {len(v)}" for k, v in out.items())
            raise DatasetFormatError(path, "rows", f"columns of different lengths ({lengths})")
        return out, first

    def _read_frame(self, path: Path, fmt: str, names: list[str]) -> dict[str, Any]:
        import pandas as pd

        try:
            if fmt == "parquet":
                df = pd.read_parquet(path)
            else:
                sep = self.options["delimiter"] or ("\t" if fmt == "tsv" else ",")
                df = pd.read_csv(path, sep=sep, skipinitialspace=True, encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise DatasetFormatError(path, "file", f"not a text file ({exc.reason} at byte {exc.start})") from None
        except (ValueError, OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise DatasetFormatError(path, "file", f"not a readable {fmt} table: {exc}".strip()) from None
        df.columns = [str(c).strip() for c in df.columns]
        missing = [c for c in names if c not in df.columns]
        if missing:
            raise DatasetFormatError(path, missing[0], f"column missing (found: {', '.join(df.columns)})")
        out = {}
        for c in names:
            values = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=np.float64)
            bad = np.isnan(values) & df[c].notna().to_numpy()
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise DatasetFormatError(path, c, f"not a number: {df[c].iloc[k]!r} on line {k + 2}")
            out[c] = values if df[c].dtype.kind != "i" else df[c].to_numpy()
        return out

    @staticmethod
    def _read_npz(path: Path, names: list[str]) -> dict[str, np.ndarray]:
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [c for c in names if c not in z.files]
                if missing:
                    raise DatasetFormatError(path, missing[0], f"array missing (file has: {', '.join(z.files)})")
                return {c: z[c] for c in names}
        except (ValueError, OSError, EOFError) as exc:
            raise DatasetFormatError(path, "file", f"not a readable .npz file: {exc}") from None

    @staticmethod
    def _matrix(path: Path, key: str, cols: list[str], raw: dict[str, Any], width: int) -> np.ndarray:
        """The columns of ``key`` as an (N, width) array (integer time kept exact as int64)."""
        arrays = []
        for c in cols:
            a = np.asarray(raw[c])
            if a.dtype.kind not in "biuf":
                raise DatasetFormatError(path, c, f"not numeric (dtype {a.dtype})")
            if len(cols) == 1 and width > 1:
                if a.ndim == 2 and a.shape[0] == width and a.shape[1] != width:
                    a = a.T  # MATLAB's 3×N
                if a.ndim != 2 or a.shape[1] != width:
                    raise DatasetFormatError(path, c, f"expected an (N, {width}) array for {key}, got {a.shape}")
                return a.astype(np.float64)
            a = a.reshape(-1) if a.ndim == 2 and 1 in a.shape else a
            if a.ndim != 1:
                raise DatasetFormatError(path, c, f"expected one column, got shape {a.shape}")
            arrays.append(a)
        if key == "time" and arrays[0].dtype.kind in "iu":
            return arrays[0].astype(np.int64)[:, None]
        return np.column_stack([a.astype(np.float64) for a in arrays])

    # -- the trial --------------------------------------------------------------------------
    def load_trial(self, name: str) -> Trial:
        path = self._lookup(name)
        cols, first = self.read_columns(path)
        o = self.options
        n = len(cols["acc"])
        cleanup: dict[str, Any] = {}
        sensor_keys = [k for k in ("time", "acc", "gyr", "mag") if k in cols]
        bad = np.zeros(n, bool)
        for key in sensor_keys:
            missing = ~np.isfinite(cols[key].astype(np.float64)).all(axis=1)
            if missing.any() and o["fill"] != "drop":
                k = int(np.argmax(missing))
                col = self._columns(key)[int(np.argmax(~np.isfinite(cols[key][k].astype(np.float64))))]
                where = f"line {k + first}" if first > 1 else f"row {k + 1}"
                raise DatasetFormatError(path, col, f"empty or NaN sensor value on {where} (data row {k + 1}); "
                                         f"{int(missing.sum())} such rows in {key}. imubench does not invent sensor "
                                         f"data: fix the file, or set fill = \"drop\" to drop those rows")
            bad |= missing
        if bad.any():
            cols = {k: v[~bad] for k, v in cols.items()}
            cleanup["nan_sensor_rows_dropped"] = int(bad.sum())
            n = len(cols["acc"])
        if n < 2:
            raise DatasetFormatError(path, "rows", f"{n} usable rows; a trial needs at least 2")
        meta_time: dict[str, Any]
        if "time" in cols:
            raw_t = cols["time"][:, 0]
            scale = UNITS["time"][o["time"]["unit"]]
            t = (raw_t - raw_t[0]).astype(np.float64) * scale
            check_time(path, o["time"]["column"], t, row_offset=first)
            fs = float(1.0 / np.median(np.diff(t)))
            meta_time = {"column": o["time"]["column"], "unit": o["time"]["unit"], "first_value": raw_t[0].item()}
        else:
            fs = float(o["fs"])
            t = np.arange(n) / fs
            meta_time = {"fs_hz": fs}
        M = _axes_matrix(o["axes"]) if o["axes"] else np.eye(3)
        acc = cols["acc"] * UNITS["acc"][o["acc"]["unit"]] @ M.T
        gyr = cols["gyr"] * UNITS["gyr"][o["gyr"]["unit"]] @ M.T
        mag = cols["mag"] * UNITS["mag"][o["mag"]["unit"]] @ M.T if "mag" in cols else None
        q, ref = self._reference(path, cols.get("quat"), n, first)
        frame = (o["quat"] or {}).get("frame", "ENU")
        mask = np.ones(n, bool)
        if "mask" in cols:
            m = cols["mask"][:, 0]
            mask = np.isfinite(m) & (m != 0)
        meta = {**self.base_meta(name, [path]), "format": self.format_of(path), "time": meta_time,
                "reference": ref, "cleanup": cleanup}
        return Trial(dataset=self.name, name=name, t=t, fs=fs, gyr=gyr, acc=acc, mag=mag, quat_ref=q,
                     ref_frame=ARBITRARY_HEADING.get(frame, "ENU"),
                     heading_valid=o["quat"] is not None and frame not in ARBITRARY_HEADING, eval_mask=mask,
                     source=str(path), meta=meta)

    def _reference(self, path: Path, raw: np.ndarray | None, n: int, first: int) -> tuple[np.ndarray, dict[str, Any]]:
        """The reference as ``w, x, y, z`` sensor -> ENU, or sensor -> a z-up frame of arbitrary
        heading for ``frame = "z-up"``/``"z-down"`` (NaN rows in gaps), and its record."""
        if raw is None:
            return np.full((n, 4), np.nan), {"source": "none (no quat columns): sensor checks only, scores n/a"}
        spec = self.options["quat"]
        q = raw[:, [3, 0, 1, 2]] if spec.get("order", "wxyz") == "xyzw" else raw.copy()
        q[~np.isfinite(q).all(axis=1)] = np.nan  # an empty cell makes the row a gap
        q, rec = reference_quaternions(path, "quat", q, row_offset=first)
        if spec.get("direction", "sensor_to_earth") == "earth_to_sensor":
            q = Q.conj(q)
        if spec.get("frame", "ENU") in ("NED", "z-down"):
            q = Q.mul(np.broadcast_to(Q_ENU_NED, q.shape), q)
        how = ", ".join((spec.get("order", "wxyz"), spec.get("direction", "sensor_to_earth"), spec.get("frame", "ENU")))
        return q, {"source": f"columns {', '.join(self._columns('quat'))} ({how})", **rec}
