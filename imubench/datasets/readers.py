"""Readers of the published file formats that fail with a :class:`~imubench.datasets.base.DatasetFormatError`
naming the file and the field (column, HDF5 key, .mat variable) and, where it helps, the line,
instead of deep inside numpy: :func:`read_csv_numeric`, :func:`read_hdf5_arrays`,
:func:`read_mat`, :func:`as_matrix`; plus :func:`require_file` and :func:`sha256_file`.
"""
from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .base import DataNotFoundError, DatasetFormatError

if TYPE_CHECKING:  # pandas is imported where a table is read
    import pandas as pd

__all__ = ["git_blob_sha1", "check_git_blobs", "read_csv_numeric", "read_hdf5_arrays", "read_mat", "as_matrix",
           "header_key", "CsvColumns",
           "require_file", "sha256_file"]


def require_file(path: Path, what: str) -> Path:
    """``path`` if it is a non-empty file, else :class:`DataNotFoundError` / :class:`DatasetFormatError`."""
    if not path.is_file():
        raise DataNotFoundError(f"{what}: file not found: {path}")
    if path.stat().st_size == 0:
        raise DatasetFormatError(path, "file", "empty file (0 bytes)")
    return path


def _hash_file(h: Any, path: str | os.PathLike) -> str:
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def sha256_file(path: str | os.PathLike) -> str:
    """The sha256 of a file's content, hex (read in 1 MiB chunks)."""
    return _hash_file(hashlib.sha256(), path)


def git_blob_sha1(path: str | os.PathLike) -> str:
    """Git's blob id of a file: SHA-1 of ``b"blob <size>\\0"`` followed by its bytes (hex)."""
    return _hash_file(hashlib.sha1(f"blob {Path(path).stat().st_size}\0".encode()), path)


def check_git_blobs(folder: Path, blobs: dict[str, str]) -> list[tuple[str, str, str | None]]:
    """``[(relative path, expected blob id, found blob id or None when the file is missing)]``."""
    out = []
    for rel, want in sorted(blobs.items()):
        p = Path(folder) / rel
        out.append((rel, want.lower(), git_blob_sha1(p) if p.is_file() else None))
    return out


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
    missing field, and takes an extra field in the first data line for a column (padding every
    other line), either of which shifts the columns after it (the unterminated last line
    excepted: it is dropped as possibly truncated)."""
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
    off = counts != want
    if off.any():
        k = int(np.argmax(off))
        what = "a missing" if counts[k] < want else "an extra"
        raise DatasetFormatError(path, "file", f"line {data[k][0]} has {counts[k] + 1} fields, expected {want + 1} "
                                 f"({what} value shifts the columns after it); {int(off.sum())} such lines")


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
    """``value`` as a float64 (n, width) array with n ≥ 1, else :class:`DatasetFormatError`."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DatasetFormatError(path, field, f"not numeric ({exc})") from None
    if arr.ndim == 1 and width == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != width or (n is not None and arr.shape[0] != n):
        want = f"({n if n is not None else 'N'}, {width})"
        raise DatasetFormatError(path, field, f"expected shape {want}, got {arr.shape}")
    if arr.shape[0] == 0:
        raise DatasetFormatError(path, field, f"no samples (a zero-length array of shape {arr.shape})")
    return arr
