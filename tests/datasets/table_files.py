"""Recordings as a user has them: a synthetic trial written as a table file in chosen units and
layouts, and an isolated catalogue environment (no user catalogue of the machine leaks in)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from imubench.core.constants import STANDARD_GRAVITY

TRIAL = "slow_rotation_50hz"
N = 1500          # samples kept (30 s at 50 Hz)
TIME_SCALE = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9}
MAG_SCALE = {"uT": 1.0, "nT": 1e3, "G": 1e-2}


def synthetic_trial(n: int = N):
    """The first ``n`` samples of a synthetic trial (exact reference, 9D)."""
    from imubench.datasets import get_dataset
    tr = get_dataset("synthetic").load_trial(TRIAL)
    k = slice(0, n)
    return tr.replace(t=tr.t[k], gyr=tr.gyr[k], acc=tr.acc[k], mag=tr.mag[k], quat_ref=tr.quat_ref[k],
                      eval_mask=tr.eval_mask[k])


def trial_frame(tr, time_unit: str = "ms", acc_unit: str = "g", gyr_unit: str = "deg/s", mag_unit: str = "uT",
                order: str = "xyzw") -> pd.DataFrame:
    """The trial as named columns in the given units; the reference in ``order``."""
    acc = tr.acc / (STANDARD_GRAVITY if acc_unit == "g" else 1.0)
    gyr = np.degrees(tr.gyr) if gyr_unit == "deg/s" else tr.gyr
    mag = tr.mag * MAG_SCALE[mag_unit]
    cols = {"time": tr.t * TIME_SCALE[time_unit]}
    if time_unit == "ns":
        cols["time"] = np.round(cols["time"]).astype(np.int64) + 1_700_000_000_000_000_000  # epoch ns
    cols.update({f"acc_{a}": acc[:, i] for i, a in enumerate("xyz")})
    cols.update({f"gyr_{a}": gyr[:, i] for i, a in enumerate("xyz")})
    cols.update({f"mag_{a}": mag[:, i] for i, a in enumerate("xyz")})
    q = tr.quat_ref
    for c in order:
        cols[f"q{c}"] = q[:, "wxyz".index(c)]
    cols["moving"] = tr.eval_mask.astype(int)
    return pd.DataFrame(cols)


def write_catalogue(path: Path, name: str, folder: str, options: str) -> Path:
    """A catalogue with one ``table`` entry; ``options`` is the body of its options table."""
    path.write_text(f'[datasets.{name}]\nadapter = "table"\npath = "{folder}"\n\n[datasets.{name}.options]\n'
                    f"{options}\n", encoding="utf-8")
    return path


CSV_OPTIONS = '''files = "*.csv"
time = { column = "time", unit = "ms" }
acc = { columns = ["acc_x", "acc_y", "acc_z"], unit = "g" }
gyr = { columns = ["gyr_x", "gyr_y", "gyr_z"], unit = "deg/s" }
mag = { columns = ["mag_x", "mag_y", "mag_z"], unit = "uT" }
quat = { columns = ["qx", "qy", "qz", "qw"], order = "xyzw", direction = "sensor_to_earth", frame = "ENU" }
mask = { column = "moving" }'''


#: the recordings of docs/your-data.md: synthetic trials written as a user's CSV files
DOC_RECORDINGS = {"walk_1": "slow_rotation_100hz", "walk_2": "fast_rotation_200hz"}


def write_doc_recordings(folder: Path) -> list[Path]:
    """``folder/walk_1.csv`` and ``walk_2.csv``: time in ms, acc in g, gyro in deg/s, mag in µT,
    the reference as qx, qy, qz, qw, and a 0/1 ``moving`` column."""
    from imubench.datasets import get_dataset
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, trial in DOC_RECORDINGS.items():
        df = trial_frame(get_dataset("synthetic").load_trial(trial))
        df.to_csv(folder / f"{name}.csv", index=False, float_format="%.6f")
        out.append(folder / f"{name}.csv")
    return out
