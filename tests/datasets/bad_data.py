"""Generators of bad dataset files for the bad-data matrix (issue 14 §4).

Each writes a damaged copy of one trial into a fresh data root, from either a fixture
(``published_layouts``) or a real published file, in the published format:

- BROAD HDF5 (:func:`broad_copy`): the arrays and the ``sampling_rate`` attribute edited;
- RepoIMU CSV (:func:`repoimu_copy`): the text edited row by row (columns ``t; qw..qz;
  ax..az; gx..gz; mx..mz``, two header rows).
"""
from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import published_layouts as layouts

BROAD_STEM = "07_undisturbed_fast_rotation_B"
REPO_NAME = "TStick_Test04_Trial3"          # the calm trial of the issue (0.29 rad/s RMS)
DEG = float(np.degrees(1.0))


def _h5_edit(path: Path, case: str) -> None:
    with h5py.File(path, "r+") as f:
        def put(key, value):
            del f[key]
            f[key] = value

        q = f["opt_quat"][()]
        if case == "zero_gyro":
            put("imu_gyr", np.zeros_like(f["imu_gyr"][()]))
        elif case == "conjugated":
            put("opt_quat", q * np.array([1.0, -1.0, -1.0, -1.0]))
        elif case == "xyzw":
            put("opt_quat", q[:, [1, 2, 3, 0]])
        elif case == "sampling_rate":
            f.attrs["sampling_rate"] = 200.0 if f.attrs["sampling_rate"] > 250 else f.attrs["sampling_rate"] * 0.7
        elif case == "acc_spike":
            acc = f["imu_acc"][()]
            acc[len(acc) // 2] = 1e30
            put("imu_acc", acc)
        elif case == "mag_spike":
            mag = f["imu_mag"][()]
            mag[len(mag) // 2, 0] = 1e30
            put("imu_mag", mag)
        elif case == "zero_length":
            for key in ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement"):
                shape = f[key].shape
                put(key, np.zeros((0,) + shape[1:], dtype=f[key].dtype))
        elif case != "good":
            raise ValueError(case)


def broad_copy(root: Path, case: str, real: Path | None = None) -> Path:
    """``root/broad/data_hdf5/<BROAD_STEM>.hdf5`` with ``case`` applied; from ``real`` (the data
    root holding the published BROAD) when given, else from a fixture."""
    if real is not None:
        dst = root / "broad" / "data_hdf5" / f"{BROAD_STEM}.hdf5"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(real / "broad" / "data_hdf5" / f"{BROAD_STEM}.hdf5", dst)
        shutil.copyfile(real / "broad" / "trials.json", root / "broad" / "trials.json")
    else:
        dst = layouts.write_broad(root / "broad", BROAD_STEM, layouts.motion(100.0, 20.0, seed=5), 100.0, "hdf5")
    _h5_edit(dst, case)
    return dst


def _csv_edit(path: Path, case: str) -> None:
    lines = path.read_text().splitlines(keepends=True)
    head, rows = lines[:2], lines[2:]
    cells = [r.rstrip("\r\n").split(";") for r in rows]

    def scaled(idx, k):
        for c in cells:
            for i in idx:
                c[i] = repr(float(c[i]) * k)

    if case == "gyro_deg_s":
        scaled((8, 9, 10), DEG)
    elif case == "time_ms":
        scaled((0,), 1000.0)
    elif case == "gap_30s":
        for c in cells[len(cells) // 2:]:
            c[0] = repr(float(c[0]) + 30.0)
    elif case == "zero_gyro":
        for c in cells:
            c[8:11] = ["0", "0", "0"]
    elif case == "extra_field_first_row":
        cells[0].insert(6, cells[0][5])          # a repeated acc value: every column after it shifts
    elif case == "extra_field_inside":
        cells[len(cells) // 2].insert(6, cells[len(cells) // 2][5])
    elif case != "good":
        raise ValueError(case)
    path.write_text("".join(head) + "".join(";".join(c) + "\n" for c in cells))


def repoimu_copy(root: Path, case: str, real: Path | None = None) -> Path:
    """``root/repoimu/TStick/<REPO_NAME>.csv`` with ``case`` applied (real file or fixture)."""
    if real is not None:
        dst = root / "repoimu" / "TStick" / f"{REPO_NAME}.csv"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(real / "repoimu" / "TStick" / f"{REPO_NAME}.csv", dst)
        dst.chmod(0o644)
    else:
        dst = layouts.write_repoimu_tstick(root / "repoimu", REPO_NAME, layouts.motion(100.0, 20.0, seed=7,
                                                                                       rate_deg=15.0),
                                     layouts.rotation((1, 0, 0), 2.0))
    _csv_edit(dst, case)
    return dst
