"""Machinery shared by the real-dataset adapters.

- :class:`DatasetFormatError`: a file that cannot be turned into a trial; the message names the
  file and the field (column, HDF5 key, .mat variable) and, where it helps, the row.
- Readers that fail that way instead of deep inside numpy: :func:`read_csv_numeric`,
  :func:`read_hdf5_arrays`, :func:`read_mat`.
- Clean-ups that are recorded, never silent: :func:`drop_duplicate_rows`, :func:`check_time`,
  :func:`reference_quaternions`, :func:`check_finite`.
- :func:`slerp_resample`: a reference quaternion series onto the IMU time base (NaN across gaps).
- :class:`CatalogAdapter`: a :class:`~imubench.datasets.base.DatasetAdapter` whose folder, splits
  and options come from ``datasets.toml``.

Units and frames follow :mod:`imubench.core.trial`: seconds, rad/s, m/s² specific force, µT,
quaternions ``w, x, y, z`` sensor -> reference.
"""
from __future__ import annotations

import fnmatch
import hashlib
import inspect
import os
import re
import sys
from functools import cached_property
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..core import quat as Q
from .base import DataNotFoundError, DatasetAdapter
from .config import dataset_entry

__all__ = [
    "DatasetFormatError", "read_csv_numeric", "read_hdf5_arrays", "read_mat", "drop_duplicate_rows",
    "check_time", "check_finite", "reference_quaternions", "slerp_resample", "CatalogAdapter",
    "STANDARD_GRAVITY", "require_file",
]

STANDARD_GRAVITY = 9.80665  # m/s², the conversion from "G" used by phone APIs


class DatasetFormatError(ValueError):
    """A dataset file is unreadable, incomplete or inconsistent; names file and field."""

    def __init__(self, path: str | os.PathLike, field: str, message: str):
        self.path, self.field = str(path), field
        super().__init__(f"{path}: field '{field}': {message}")


def require_file(path: Path, what: str) -> Path:
    """``path`` if it is a non-empty file, else :class:`DataNotFoundError` / :class:`DatasetFormatError`."""
    if not path.is_file():
        raise DataNotFoundError(f"{what}: file not found: {path}")
    if path.stat().st_size == 0:
        raise DatasetFormatError(path, "file", "empty file (0 bytes)")
    return path


# -- readers ----------------------------------------------------------------------------------
def header_key(name: str) -> str:
    """A header cell's name without ``#``, spaces and a unit: ``"#timestamp [ns]"`` -> ``"timestamp"``."""
    return re.split(r"[\s\[]", str(name).strip().lstrip("#").strip() + " ")[0]


class CsvColumns(dict):
    """``{column: array}`` plus ``notes``: clean-ups made while reading (for ``meta["cleanup"]``)."""

    def __init__(self, *args, notes: dict[str, Any] | None = None, **kw):
        super().__init__(*args, **kw)
        self.notes = dict(notes or {})


def _unterminated(path: Path) -> bool:
    with open(path, "rb") as fh:
        fh.seek(-1, os.SEEK_END)
        return fh.read(1) not in (b"\n", b"\r")


def _checked_rows(path: Path, df: pd.DataFrame, sep: str, skip: int, comment: str | None
                  ) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Rows of a parsed table after the field-count check, the unterminated last line dropped
    (and counted in the returned notes)."""
    _check_field_counts(path, sep, skip, comment, len(df))
    notes: dict[str, Any] = {}
    if len(df) and _unterminated(path):
        df = df.iloc[:-1]
        notes["unterminated_last_line_dropped"] = 1
    return df, notes


def _check_field_counts(path: Path, sep: str, skip: int, comment: str | None, n_rows: int) -> None:
    """Every data line must have as many fields as the others: pandas silently pads a line with a
    missing field, which would shift the columns after it (the unterminated last line excepted:
    it is dropped as possibly truncated)."""
    with open(path, encoding="utf-8", errors="replace", newline="") as fh:
        text = fh.read()
    lines = text.splitlines()
    data = [(i + 1, ln.count(sep)) for i, ln in enumerate(lines[skip:], start=skip)
            if ln.strip() and not (comment and ln.lstrip().startswith(comment))]
    if not text.endswith(("\n", "\r")):
        data = data[:-1]
    if not data:
        return
    counts = np.array([c for _, c in data])
    want = int(np.argmax(np.bincount(counts)))     # the layout's field count: the most common one
    short = counts < want
    if short.any():
        k = int(np.argmax(short))
        raise DatasetFormatError(path, "file", f"line {data[k][0]} has {counts[k] + 1} fields, expected {want + 1} "
                                 f"(a missing value shifts the columns after it); {int(short.sum())} such lines")


def _read_csv_fast(path, columns, sep, skiprows, header, allow_nan, integer, extra_ok, comment) -> CsvColumns | None:
    """The common case in one C-parser pass; None whenever anything is off (the careful reader
    then finds and names the problem). Floats are parsed round-trip exact."""
    import pandas as pd

    # pandas >= 3 parses floats round-trip exactly by default (and deprecates the option)
    exact = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
    try:
        df = pd.read_csv(path, sep=sep, skiprows=skiprows, header=0 if header else None, comment=comment,
                         skipinitialspace=True, skip_blank_lines=True, encoding="utf-8", engine="c", **exact)
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None
    if header:
        df.columns = [header_key(c) for c in df.columns]
        df = df.loc[:, ~df.columns.duplicated()]
        if any(c not in df.columns for c in columns):
            return None
    else:
        while df.shape[1] > 1 and df.iloc[:, -1].isna().all():
            df = df.iloc[:, :-1]
        if df.shape[1] < len(columns) or (df.shape[1] > len(columns) and not extra_ok):
            return None
        df = df.iloc[:, :len(columns)]
        df.columns = list(columns)
    df, notes = _checked_rows(path, df, sep, skiprows + int(header), comment)
    if len(df) == 0:
        return None
    out = CsvColumns(notes=notes)
    for col in columns:
        v = df[col]
        if col in integer:
            if v.dtype.kind != "i":
                return None
            out[col] = v.to_numpy(dtype=np.int64)
            continue
        if v.dtype.kind not in "fi":
            return None
        arr = v.to_numpy(dtype=np.float64)
        if col not in allow_nan and np.isnan(arr).any():
            return None
        out[col] = arr
    return out


def read_csv_numeric(path: Path, columns: Sequence[str], *, sep: str = ",", skiprows: int = 0,
                     header: bool = False, allow_nan: Iterable[str] = (), integer: Iterable[str] = (),
                     extra_ok: bool = True, comment: str | None = None) -> CsvColumns:
    """Read a numeric CSV table into ``{column: array}`` (float64; int64 for ``integer`` columns).

    When ``header`` is True the row after ``skiprows`` rows is the header and ``columns`` are
    looked up in it by :func:`header_key` (so ``"timestamp"`` finds ``#timestamp [ns]``); else
    ``columns`` name the first ``len(columns)`` fields in order. Every cell must parse as a
    number (``integer`` columns exactly, as int64: nanosecond timestamps exceed float64's 53-bit
    mantissa); an empty cell is allowed only in the ``allow_nan`` columns. Errors name the file,
    the column and the line number (1-based, as an editor shows it). A last line without a
    newline may be cut short (a truncated download): it is dropped and counted in ``notes``.
    """
    import pandas as pd

    require_file(path, "CSV table")
    allow_nan, integer = set(allow_nan), set(integer)
    fast = _read_csv_fast(path, columns, sep, skiprows, header, allow_nan, integer, extra_ok, comment)
    if fast is not None:
        return fast
    # the careful path: every cell as text, so that an error can name the line and the cell
    try:
        df = pd.read_csv(path, sep=sep, skiprows=skiprows, header=0 if header else None, dtype=str,
                         keep_default_na=False, comment=comment, skipinitialspace=True,
                         skip_blank_lines=True, encoding="utf-8", engine="c")
    except UnicodeDecodeError as exc:
        raise DatasetFormatError(path, "file", f"not a text file ({exc.reason} at byte {exc.start})") from None
    except pd.errors.EmptyDataError:
        raise DatasetFormatError(path, "file", "no data rows") from None
    except pd.errors.ParserError as exc:
        raise DatasetFormatError(path, "file", f"malformed CSV: {exc}".strip()) from None
    first_line = skiprows + (2 if header else 1)
    if header:
        names = [header_key(c) for c in df.columns]
        missing = [c for c in columns if c not in names]
        if missing:
            found = ", ".join(str(c).strip() for c in df.columns)
            raise DatasetFormatError(path, missing[0], f"column missing from the header (found: {found})")
        df.columns = names
        df = df.loc[:, ~df.columns.duplicated()]
    else:
        # a trailing separator yields an empty last field on every line: not a column
        while df.shape[1] > 1 and (df.iloc[:, -1].fillna("").str.strip() == "").all():
            df = df.iloc[:, :-1]
        if df.shape[1] < len(columns):
            raise DatasetFormatError(path, columns[df.shape[1]],
                                     f"column missing: expected {len(columns)} columns ({', '.join(columns)}), "
                                     f"found {df.shape[1]}")
        if df.shape[1] > len(columns) and not extra_ok:
            raise DatasetFormatError(path, "file", f"expected {len(columns)} columns, found {df.shape[1]}")
        df = df.iloc[:, :len(columns)]
        df.columns = list(columns)
    df, notes = _checked_rows(path, df, sep, skiprows + int(header), comment)
    if len(df) == 0:
        raise DatasetFormatError(path, "file", "no data rows")
    out = CsvColumns(notes=notes)
    for col in columns:
        raw = df[col].astype(str).str.strip()
        if col in integer:
            ok = raw.str.fullmatch(r"[+-]?\d+").to_numpy()
            if not ok.all():
                k = int(np.flatnonzero(~ok)[0])
                raise DatasetFormatError(path, col, f"not an integer: {raw.iloc[k]!r} on line {first_line + k}")
            try:
                out[col] = raw.astype(np.int64).to_numpy()
            except (OverflowError, ValueError):
                raise DatasetFormatError(path, col, "integer out of the int64 range") from None
            continue
        values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64)
        empty = (raw == "").to_numpy() | df[col].isna().to_numpy()
        bad = np.isnan(values) & ~empty & ~raw.str.lower().isin(["nan"]).to_numpy()
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise DatasetFormatError(path, col, f"not a number: {raw.iloc[k]!r} on line {first_line + k}")
        if col not in allow_nan and (empty.any() or np.isnan(values).any()):
            k = int(np.flatnonzero(empty | np.isnan(values))[0])
            hint = " (truncated file?)" if k == len(values) - 1 else ""
            raise DatasetFormatError(path, col, f"missing or NaN value on line {first_line + k}{hint}; "
                                     f"{int((empty | np.isnan(values)).sum())} such rows")
        out[col] = values
    return out


def read_hdf5_arrays(path: Path, keys: Sequence[str], optional: Sequence[str] = (),
                     attrs: Sequence[str] = ()) -> dict[str, Any]:
    """Datasets ``keys`` (required) and ``optional`` plus root attributes ``attrs`` of an HDF5 file.

    A key may be a path (``"synced/gyro"``). Missing keys, unreadable or truncated files raise
    :class:`DatasetFormatError` naming the key.
    """
    import h5py

    require_file(path, "HDF5 file")
    out: dict[str, Any] = {}
    try:
        with h5py.File(path, "r") as f:
            for key in list(keys) + list(optional):
                if key not in f:
                    if key in optional:
                        continue
                    raise DatasetFormatError(path, key, f"key missing (file has: {', '.join(_h5_keys(f))})")
                obj = f[key]
                if not isinstance(obj, h5py.Dataset):
                    raise DatasetFormatError(path, key, "is a group, expected an array")
                try:
                    out[key] = obj[()]
                except OSError as exc:
                    raise DatasetFormatError(path, key, f"unreadable (corrupted or truncated file?): {exc}") from None
            for name in attrs:
                if name in f.attrs:
                    out["@" + name] = f.attrs[name]
    except DatasetFormatError:
        raise
    except OSError as exc:  # h5py raises OSError for non-HDF5, truncated or locked files
        raise DatasetFormatError(path, "file", f"not a readable HDF5 file (truncated or corrupted?): {exc}") from None
    return out


def _h5_keys(f) -> list[str]:
    names: list[str] = []
    f.visit(names.append)
    return names[:40]


def read_mat(path: Path, keys: Sequence[str], optional: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """Variables of a MATLAB file: v4–v7 via :func:`scipy.io.loadmat`, v7.3 (HDF5) via h5py.

    v7.3 arrays are stored column-major, so they are transposed back to MATLAB's shape.
    Missing variables and unreadable files raise :class:`DatasetFormatError`.
    """
    import scipy.io

    require_file(path, "MATLAB file")
    try:
        mat = scipy.io.loadmat(path, variable_names=list(keys) + list(optional))
    except NotImplementedError:  # v7.3
        raw = read_hdf5_arrays(path, keys, optional)
        return {k: np.asarray(v).T for k, v in raw.items()}
    except (ValueError, TypeError, OSError, EOFError) as exc:
        raise DatasetFormatError(path, "file", f"not a readable .mat file (truncated or corrupted?): {exc}") from None
    except Exception as exc:  # scipy raises assorted errors on corrupted streams (e.g. zlib.error)
        raise DatasetFormatError(path, "file", f"not a readable .mat file: {type(exc).__name__}: {exc}") from None
    out = {}
    for key in list(keys) + list(optional):
        if key not in mat:
            if key in optional:
                continue
            found = sorted(k for k in mat if not k.startswith("__"))
            raise DatasetFormatError(path, key, f"variable missing (file has: {', '.join(found) or 'none'})")
        out[key] = mat[key]
    return out


def as_matrix(path: Path, field: str, value: Any, width: int, n: int | None = None) -> np.ndarray:
    """``value`` as a float64 (n, width) array, else :class:`DatasetFormatError`."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DatasetFormatError(path, field, f"not numeric ({exc})") from None
    if arr.ndim == 1 and width == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != width or (n is not None and arr.shape[0] != n):
        want = f"({n if n is not None else 'N'}, {width})"
        raise DatasetFormatError(path, field, f"expected shape {want}, got {arr.shape}")
    return arr


# -- clean-ups ----------------------------------------------------------------------------------
def drop_duplicate_rows(t: np.ndarray, columns: dict[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray], int]:
    """Drop rows that repeat the previous row exactly (same timestamp and same values).

    Returns the kept time, columns and the number dropped. A repeated timestamp with different
    values is left for :func:`check_time` to reject: there is no safe way to choose.
    """
    if len(t) < 2:
        return t, columns, 0
    same = np.diff(t) == 0
    for v in columns.values():
        v2 = v.reshape(len(v), -1)
        same &= np.all((v2[1:] == v2[:-1]) | (np.isnan(v2[1:]) & np.isnan(v2[:-1])), axis=1)
    keep = np.r_[True, ~same]
    n_drop = int((~keep).sum())
    if n_drop == 0:
        return t, columns, 0
    return t[keep], {k: v[keep] for k, v in columns.items()}, n_drop


def check_time(path: Path, field: str, t: np.ndarray, row_offset: int = 0) -> None:
    """Timestamps must be finite and strictly increasing; else an error naming the row."""
    if len(t) < 2:
        raise DatasetFormatError(path, field, f"needs at least 2 samples, found {len(t)}")
    bad = ~np.isfinite(t)
    if bad.any():
        raise DatasetFormatError(path, field, f"non-finite timestamp at row {int(np.argmax(bad)) + row_offset}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0)) + 1
        kind = "duplicate timestamp with different data" if dt[k - 1] == 0 else "timestamp goes backwards"
        raise DatasetFormatError(path, field, f"{kind} at row {k + row_offset} "
                                 f"(t={t[k - 1]!r} then {t[k]!r}); {int((dt <= 0).sum())} such rows")


def check_finite(path: Path, field: str, arr: np.ndarray, row_offset: int = 0) -> None:
    """Sensor samples must be finite: NaN/inf rows are an error naming the first row and count."""
    bad = ~np.all(np.isfinite(arr.reshape(len(arr), -1)), axis=1)
    if bad.any():
        raise DatasetFormatError(path, field, f"{int(bad.sum())} non-finite samples (first at row "
                                 f"{int(np.argmax(bad)) + row_offset}); imubench does not invent sensor data")


def reference_quaternions(path: Path, field: str, q: np.ndarray, *, zero_is_missing: bool = True,
                          norm_tol: float = 0.01, row_offset: int = 0) -> tuple[np.ndarray, dict[str, Any]]:
    """Validate and normalise reference quaternions ``w, x, y, z`` (N, 4).

    All-NaN rows stay NaN (reference missing); all-zero rows become NaN when ``zero_is_missing``
    (a missing reference, never identity); partly-NaN rows and norms off by more than
    ``norm_tol`` are errors. Returns the unit quaternions (sign as given) and a record
    ``{"missing_rows", "zero_rows", "norm_max_dev"}`` for the trial's ``meta``.
    """
    q = np.array(q, dtype=np.float64, copy=True)
    if q.ndim != 2 or q.shape[1] != 4:
        raise DatasetFormatError(path, field, f"expected shape (N, 4), got {q.shape}")
    fin = np.isfinite(q)
    partial = fin.any(axis=1) & ~fin.all(axis=1)
    if partial.any():
        raise DatasetFormatError(path, field, f"{int(partial.sum())} rows are partly NaN "
                                 f"(first at row {int(np.argmax(partial)) + row_offset})")
    valid = fin.all(axis=1)
    zero = valid & np.all(q == 0.0, axis=1)
    if zero_is_missing:
        q[zero] = np.nan
        valid &= ~zero
    norms = np.linalg.norm(q[valid], axis=1)
    dev = float(np.max(np.abs(norms - 1.0))) if len(norms) else 0.0
    if dev > norm_tol:
        k = int(np.flatnonzero(valid)[np.argmax(np.abs(norms - 1.0))])
        raise DatasetFormatError(path, field, f"not a unit quaternion: |q| = {np.linalg.norm(q[k]):.6f} at row "
                                 f"{k + row_offset} (tolerance {norm_tol})")
    q[valid] /= norms[:, None]
    return q, {"missing_rows": int((~valid).sum()), "zero_rows": int(zero.sum()), "norm_max_dev": dev}


def slerp_resample(t_src: np.ndarray, q_src: np.ndarray, t_dst: np.ndarray, max_gap: float) -> np.ndarray:
    """Reference quaternions at ``t_dst`` by slerp between the bracketing samples of ``t_src``.

    NaN where ``t_dst`` lies outside ``[t_src[0], t_src[-1]]``, where a bracketing sample is NaN,
    or where the bracketing samples are more than ``max_gap`` seconds apart. Times in seconds.
    """
    n = len(t_dst)
    out = np.full((n, 4), np.nan)
    if len(t_src) < 2:
        return out
    j = np.searchsorted(t_src, t_dst, side="right")
    inside = (t_dst >= t_src[0]) & (t_dst <= t_src[-1])
    j = np.clip(j, 1, len(t_src) - 1)
    t0, t1 = t_src[j - 1], t_src[j]
    ok = inside & ((t1 - t0) <= max_gap)
    q0, q1 = q_src[j - 1], q_src[j]
    ok &= np.all(np.isfinite(q0), axis=1) & np.all(np.isfinite(q1), axis=1)
    # exact hits on a sample whose neighbour is missing keep that sample
    hit0 = inside & (t_dst == t0) & np.all(np.isfinite(q0), axis=1)
    hit1 = inside & (t_dst == t1) & np.all(np.isfinite(q1), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(t1 > t0, (t_dst - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)
    if ok.any():
        out[ok] = Q.slerp(q0[ok], q1[ok], u[ok])
    out[hit0 & ~ok] = q0[hit0 & ~ok]
    out[hit1 & ~ok] = q1[hit1 & ~ok]
    return out


# -- trial numbering -----------------------------------------------------------------------------
def leading_number(name: str) -> int | None:
    """``"02_undisturbed_slow_rotation_B"`` -> 2; None without a leading number."""
    m = re.match(r"(\d+)", name)
    return int(m.group(1)) if m else None


# -- the catalogue-backed adapter ----------------------------------------------------------------
class CatalogAdapter(DatasetAdapter):
    """An adapter configured by its ``[datasets.NAME]`` table in ``datasets.toml``.

    ``path`` (sub-folder under the data root, default the name), ``options`` (adapter settings,
    overridable per instance: ``get_dataset("repoimu").with_options(align_body=False)``) and
    ``splits`` (lists of paper trial numbers, ints, or glob patterns, strings) come from there.
    Subclasses implement ``_index()`` ({trial name: files}), ``load_trial`` and
    ``trial_number``; the index is built once per instance.
    """

    default_options: dict[str, Any] = {}

    def __init__(self, data_root: str | os.PathLike | None = None, **options: Any):
        super().__init__(data_root)
        opts = dict(self.default_options)
        configured = dict(self.entry.get("options", {}))
        unknown = sorted(set(configured) - set(opts))
        if unknown:
            raise ValueError(f"datasets.toml [datasets.{self.name}.options]: unknown option(s) {unknown}; "
                             f"valid: {sorted(opts)}")
        opts.update(configured)
        bad = sorted(set(options) - set(opts))
        if bad:
            raise ValueError(f"dataset '{self.name}': unknown option(s) {bad}; valid: {sorted(opts)}")
        opts.update(options)
        self.options = opts

    def with_options(self, **options: Any) -> "CatalogAdapter":
        """A new adapter on the same data root with some options changed."""
        return type(self)(self.data_root, **{**self.options, **options})

    @property
    def entry(self) -> dict[str, Any]:
        return dataset_entry(self.name)

    def subdir(self) -> str:
        return str(self.entry.get("path", self.name))

    # -- index ---------------------------------------------------------------------------------
    @cached_property
    def index(self) -> dict[str, Any]:
        root = self.path
        if not root.is_dir():
            raise DataNotFoundError(
                f"dataset '{self.name}': folder not found: {root} (data root {self.data_root}); expected layout: "
                f"{self.entry.get('layout', 'see docs/datasets.md')}. Set --data-root / $IMUBENCH_DATA, or run "
                f"`imubench datasets fetch {self.name}`")
        return self._index()

    def _index(self) -> dict[str, Any]:
        raise NotImplementedError

    def trial_names(self) -> list[str]:
        return sorted(self.index, key=lambda n: (self.trial_number(n) or 10**9, n))

    def _lookup(self, name: str) -> Any:
        if name not in self.index:
            from ..core.names import UnknownNameError
            raise UnknownNameError(f"{self.name} trial", name, sorted(self.index))
        return self.index[name]

    def trial_files(self, name: str) -> list[Path]:
        files = self._lookup(name)
        return [Path(p) for p in (files if isinstance(files, (list, tuple)) else [files])]

    def fingerprint(self, name: str) -> str:
        """Files' content + adapter code (this module and the adapter's) + options."""
        h = hashlib.sha256(super().fingerprint(name).encode())
        h.update(inspect.getsource(sys.modules[__name__]).encode())
        h.update(inspect.getsource(sys.modules[type(self).__module__]).encode())
        h.update(repr(sorted(self.options.items())).encode())
        return h.hexdigest()

    # -- numbering and splits ------------------------------------------------------------------
    def trial_number(self, name: str) -> int | None:
        """The paper's sequence number of a trial (Table 3), None when it has none."""
        return None

    def splits(self) -> dict[str, list[str]]:
        """``[datasets.NAME.splits]``: each split a list of trial numbers (int) and/or globs (str),
        or the string ``"not OTHER"``: every trial not in split ``OTHER``."""
        names = self.trial_names()
        spec = dict(self.entry.get("splits", {}))
        out: dict[str, list[str]] = {}
        for split, members in spec.items():
            if isinstance(members, str):
                continue
            if not isinstance(members, list) or not all(isinstance(m, (int, str)) for m in members):
                raise ValueError(f"datasets.toml [datasets.{self.name}.splits] {split}: expected a list of "
                                 f"trial numbers and glob patterns, or \"not OTHER\"; got {members!r}")
            nums = {m for m in members if isinstance(m, int)}
            pats = [m for m in members if isinstance(m, str)]
            out[split] = [n for n in names if self.trial_number(n) in nums
                          or any(fnmatch.fnmatchcase(n, p) for p in pats)]
        for split, members in spec.items():
            if isinstance(members, str):
                m = re.fullmatch(r"not\s+(\S+)", members.strip())
                if not m or m.group(1) not in out:
                    raise ValueError(f"datasets.toml [datasets.{self.name}.splits] {split} = {members!r}: "
                                     f"expected \"not OTHER\" with OTHER one of {sorted(out)}")
                other = set(out[m.group(1)])
                out[split] = [n for n in names if n not in other]
        return out

    def base_meta(self, name: str, files: Iterable[Path]) -> dict[str, Any]:
        """Provenance common to all adapters: files (relative to the data root), options, number."""
        rel = []
        for p in files:
            try:
                rel.append(str(Path(p).relative_to(self.data_root)))
            except ValueError:
                rel.append(str(p))
        return {"files": rel, "adapter_options": dict(self.options), "paper_number": self.trial_number(name)}


def magnetometer_ut(mag: np.ndarray, nominal_field_ut: float) -> tuple[np.ndarray, str]:
    """A magnetometer series in µT, and a note on the unit found.

    Median |mag| in 3–1000 is taken as µT already; in 0.3–3 as arbitrary units normalised to the
    local field (Xsens "a.u.", |mag| ≈ 1) and scaled by ``nominal_field_ut`` (direction exact,
    magnitude nominal). Anything else is left to :class:`~imubench.core.trial.Trial` to reject.
    """
    med = float(np.median(np.linalg.norm(mag, axis=1)))
    if 3.0 <= med <= 1000.0:
        return mag, f"µT (median |mag| {med:.1f})"
    if 0.3 <= med < 3.0:
        return mag * nominal_field_ut, (f"a.u. normalised to the local field (median |mag| {med:.3f}), "
                                        f"× {nominal_field_ut} µT nominal")
    return mag, f"unknown (median |mag| {med:.3g})"
