"""A real BROAD trial as a user's CSV (time in ms, acc in g, gyro in deg/s, mag in µT, reference
x, y, z, w with empty cells in its gaps, a 0/1 movement column): through the table adapter, VQF
scores what it scores through the BROAD adapter on the original file."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import imubench
from imubench.core.constants import STANDARD_GRAVITY
from imubench.datasets import get_dataset
from imubench.datasets.config import use_catalogs

TRIAL = "14_undisturbed_slow_translation_with_breaks_B"   # test split; 3867 samples without reference

OPTIONS = '''[datasets.broadcsv]
adapter = "table"
path = "csv"

[datasets.broadcsv.options]
files = "*.csv"
time = { column = "t_ms", unit = "ms" }
acc = { columns = ["acc_x_g", "acc_y_g", "acc_z_g"], unit = "g" }
gyr = { columns = ["gyr_x_dps", "gyr_y_dps", "gyr_z_dps"], unit = "deg/s" }
mag = { columns = ["mag_x_uT", "mag_y_uT", "mag_z_uT"], unit = "uT" }
quat = { columns = ["qx", "qy", "qz", "qw"], order = "xyzw", direction = "sensor_to_earth", frame = "ENU" }
mask = { column = "movement" }
'''


def test_broad_trial_as_csv_gives_the_same_vqf_error(shared_data, tmp_path, monkeypatch):
    monkeypatch.delenv("IMUBENCH_CATALOG", raising=False)
    monkeypatch.chdir(tmp_path)
    broad = get_dataset("broad", shared_data)
    if TRIAL not in broad.trial_names():
        pytest.skip(f"BROAD trial {TRIAL} not in {shared_data}/broad")
    tr = broad.load_trial(TRIAL)
    gaps = ~np.isfinite(tr.quat_ref).all(axis=1)
    assert gaps.sum() > 1000
    df = pd.DataFrame({"t_ms": tr.t * 1e3,
                       **{f"acc_{a}_g": tr.acc[:, i] / STANDARD_GRAVITY for i, a in enumerate("xyz")},
                       **{f"gyr_{a}_dps": np.degrees(tr.gyr[:, i]) for i, a in enumerate("xyz")},
                       **{f"mag_{a}_uT": tr.mag[:, i] for i, a in enumerate("xyz")},
                       **{f"q{c}": tr.quat_ref[:, "wxyz".index(c)] for c in "xyzw"},
                       "movement": tr.eval_mask.astype(int)})
    (tmp_path / "csv").mkdir()
    csv = tmp_path / "csv" / f"{TRIAL}.csv"
    df.to_csv(csv, index=False)
    line = csv.read_text().splitlines()[1 + int(np.argmax(gaps))]
    assert line.endswith(",,,,0") or line.endswith(",,,,1")          # empty cells in the gaps
    (tmp_path / "imubench.toml").write_text(OPTIONS)
    try:
        table = get_dataset("broadcsv").load_trial(TRIAL)
        np.testing.assert_array_equal(~np.isfinite(table.quat_ref).all(axis=1), gaps)
        np.testing.assert_array_equal(table.eval_mask, tr.eval_mask)
        kw = dict(executor="serial", cache=False, trials=TRIAL, results_dir=tmp_path / "results")
        want = imubench.run(["vqf", "vqf9d"], ["broad"], data_root=str(shared_data), **kw)
        got = imubench.run(["vqf", "vqf9d"], ["broadcsv"], **kw)
    finally:
        use_catalogs(())
    want = want.set_index("estimator")["inclination"]
    got = got.set_index("estimator")["inclination"]
    for est in ("vqf", "vqf9d"):
        assert 0.3 < want[est] < 10 and abs(got[est] - want[est]) < 0.02, (est, got[est], want[est])
