"""The generic ``table`` adapter: every format, unit, reference convention, axis remap, gap and
missing-value rule of its catalogue entry, against the synthetic trial it was written from."""
from __future__ import annotations

import h5py
import numpy as np
import pytest
import scipy.io
import table_files

from imubench.core import quat as Q
from imubench.core.errors import UsageError
from imubench.core.names import UnknownNameError
from imubench.datasets import DatasetFormatError, get_dataset
from imubench.datasets.config import use_catalogs
from imubench.datasets.verify import verify_dataset


@pytest.fixture(autouse=True)
def isolated(tmp_path, monkeypatch):
    """No catalogue but the built-in one, whatever the machine has; cwd = tmp_path."""
    monkeypatch.delenv("IMUBENCH_CATALOG", raising=False)
    monkeypatch.delenv("IMUBENCH_DATASETS_TOML", raising=False)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "rec").mkdir()
    yield
    use_catalogs(())


@pytest.fixture(scope="module")
def trial():
    return table_files.synthetic_trial()


def angle_deg(a, b):
    return np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(a * b, axis=1)), 0, 1)))


def catalogue(tmp_path, options: str, name: str = "mine", folder: str = "rec"):
    (tmp_path / folder).mkdir(exist_ok=True)
    table_files.write_catalogue(tmp_path / "imubench.toml", name, folder, options)


def assert_same(got, want, mag=True, atol=1e-9):
    assert got.n == want.n
    np.testing.assert_allclose(got.t - got.t[0], want.t - want.t[0], atol=1e-9)
    np.testing.assert_allclose(got.acc, want.acc, atol=atol)
    np.testing.assert_allclose(got.gyr, want.gyr, atol=atol)
    if mag:
        np.testing.assert_allclose(got.mag, want.mag, atol=atol * 100)
    assert np.nanmax(angle_deg(got.quat_ref, want.quat_ref)) < 1e-5
    assert got.fs == pytest.approx(want.fs, rel=1e-9) and got.ref_frame == "ENU" and got.heading_valid


def test_csv_in_g_deg_s_ms_xyzw_with_mask_reads_as_the_trial(tmp_path, trial):
    catalogue(tmp_path, table_files.CSV_OPTIONS)
    table_files.trial_frame(trial).to_csv(tmp_path / "rec" / "walk.csv", index=False)
    ad = get_dataset("mine")
    assert ad.trial_names() == ["walk"] and ad.path == tmp_path / "rec"
    got = ad.load_trial("walk")
    assert_same(got, trial)
    np.testing.assert_array_equal(got.eval_mask, trial.eval_mask)
    assert got.meta["format"] == "csv" and got.meta["reference"]["missing_rows"] == 0


FORMAT_WRITERS = {
    "tsv": lambda df, p: df.to_csv(p, sep="\t", index=False),
    "parquet": lambda df, p: df.to_parquet(p, index=False),
}


@pytest.mark.parametrize("fmt,suffix", [("tsv", ".tsv"), ("parquet", ".parquet")])
def test_tsv_and_parquet(tmp_path, trial, fmt, suffix):
    catalogue(tmp_path, table_files.CSV_OPTIONS.replace('"*.csv"', f'"*{suffix}"'))
    FORMAT_WRITERS[fmt](table_files.trial_frame(trial), tmp_path / "rec" / f"walk{suffix}")
    got = get_dataset("mine").load_trial("walk")
    assert_same(got, trial) and got.meta["format"] == fmt


ARRAY_OPTIONS = '''files = "*.{ext}"
fs = 50.0
acc = {{ columns = "imu/acc", unit = "m/s2" }}
gyr = {{ columns = ["imu/gyr"], unit = "rad/s" }}
mag = {{ columns = "imu/mag", unit = "nT" }}
quat = {{ columns = "ref/quat", order = "wxyz" }}'''


@pytest.mark.parametrize("fmt", ["hdf5", "mat", "npz"])
def test_hdf5_mat_npz_with_one_n_by_3_array_per_sensor(tmp_path, trial, fmt):
    """``columns`` may name one (N, 3) array (MATLAB's 3×N too); names with '/' are HDF5 paths."""
    arrays = {"imu/acc": trial.acc, "imu/gyr": trial.gyr, "imu/mag": trial.mag * 1e3, "ref/quat": trial.quat_ref}
    ext = {"hdf5": "h5", "mat": "mat", "npz": "npz"}[fmt]
    path = tmp_path / "rec" / f"walk.{ext}"
    opts = ARRAY_OPTIONS.format(ext=ext)
    catalogue(tmp_path, opts)
    if fmt == "hdf5":
        with h5py.File(path, "w") as f:
            for k, v in arrays.items():
                f[k] = v
    else:
        flat = {k.split("/")[1]: v for k, v in arrays.items()}
        flat["gyr"] = flat["gyr"].T  # a 3×N variable
        catalogue(tmp_path, opts.replace("imu/", "").replace("ref/", ""))
        if fmt == "mat":
            scipy.io.savemat(path, flat)
        else:
            np.savez(path, **flat)
    got = get_dataset("mine").load_trial("walk")
    assert_same(got, trial) and got.meta["format"] == fmt


@pytest.mark.parametrize("unit", ["s", "us", "ns"])
def test_time_units_and_integer_epoch_nanoseconds(tmp_path, trial, unit):
    catalogue(tmp_path, table_files.CSV_OPTIONS.replace('unit = "ms" }', f'unit = "{unit}" }}'))
    table_files.trial_frame(trial, time_unit=unit).to_csv(tmp_path / "rec" / "walk.csv", index=False)
    got = get_dataset("mine").load_trial("walk")
    np.testing.assert_allclose(got.t, trial.t - trial.t[0], atol=1e-9)
    if unit == "ns":
        assert got.meta["time"]["first_value"] == 1_700_000_000_000_000_000 + round(trial.t[0] * 1e9)


@pytest.mark.parametrize("unit", ["nT", "G"])
def test_magnetometer_units(tmp_path, trial, unit):
    catalogue(tmp_path, table_files.CSV_OPTIONS.replace('unit = "uT"', f'unit = "{unit}"'))
    table_files.trial_frame(trial, mag_unit=unit).to_csv(tmp_path / "rec" / "walk.csv", index=False)
    np.testing.assert_allclose(get_dataset("mine").load_trial("walk").mag, trial.mag, atol=1e-9)


def test_magnetometer_in_arbitrary_units_keeps_its_direction(tmp_path, trial):
    catalogue(tmp_path, table_files.CSV_OPTIONS.replace('unit = "uT"', 'unit = "au"'))
    df = table_files.trial_frame(trial)
    norm = np.linalg.norm(trial.mag, axis=1).mean()
    for a in "xyz":
        df[f"mag_{a}"] /= norm
    df.to_csv(tmp_path / "rec" / "walk.csv", index=False)
    mag = get_dataset("mine").load_trial("walk").mag
    np.testing.assert_allclose(mag / np.linalg.norm(mag, axis=1)[:, None],
                               trial.mag / np.linalg.norm(trial.mag, axis=1)[:, None], atol=1e-12)
    assert np.median(np.linalg.norm(mag, axis=1)) == pytest.approx(50.0, rel=0.05)


def test_reference_earth_to_sensor_in_ned_is_turned_into_sensor_to_enu(tmp_path, trial):
    """A NED reference of the inverse rotation: the adapter conjugates and rotates it to ENU."""
    q_ned_enu = Q.conj(np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0]))
    q_file = Q.conj(Q.mul(np.broadcast_to(q_ned_enu, trial.quat_ref.shape), trial.quat_ref))  # earth(NED)->sensor
    df = table_files.trial_frame(trial, order="wxyz")
    for i, c in enumerate("wxyz"):
        df[f"q{c}"] = q_file[:, i]
    df.to_csv(tmp_path / "rec" / "walk.csv", index=False)
    catalogue(tmp_path, table_files.CSV_OPTIONS.replace(
        '["qx", "qy", "qz", "qw"], order = "xyzw", direction = "sensor_to_earth", frame = "ENU"',
        '["qw", "qx", "qy", "qz"], order = "wxyz", direction = "earth_to_sensor", frame = "NED"'))
    got = get_dataset("mine").load_trial("walk")
    assert np.max(angle_deg(got.quat_ref, trial.quat_ref)) < 1e-5
    # gravity check: the reference's "up" in the sensor frame is what the accelerometer sees at rest
    up = Q.rotate(Q.conj(got.quat_ref[:10]), np.array([0.0, 0.0, 1.0]))
    acc = got.acc[:10] / np.linalg.norm(got.acc[:10], axis=1)[:, None]
    assert np.min(np.sum(up * acc, axis=1)) > 0.99


@pytest.mark.parametrize("frame", ["z-up", "z-down"])
def test_mocap_reference_of_arbitrary_heading_is_scored_heading_aligned(tmp_path, trial, frame):
    """A motion-capture world frame whose vertical is z (up, or down) and whose x points anywhere
    (here 73° from east): ``frame = "z-up"``/``"z-down"`` keeps the tilt and marks the heading
    arbitrary, so inclination and total_aligned score as with the ENU reference and heading is n/a."""
    from imubench import evaluate
    from imubench.estimators import get_estimator
    turn = np.array([np.cos(np.radians(73) / 2), 0.0, 0.0, np.sin(np.radians(73) / 2)])   # world x 73° off east
    q_world = Q.mul(np.broadcast_to(Q.conj(turn), trial.quat_ref.shape), trial.quat_ref)
    if frame == "z-down":                                                # 180° about the world's x: z down
        q_world = Q.mul(np.broadcast_to(np.array([0.0, 1.0, 0.0, 0.0]), q_world.shape), q_world)
    df = table_files.trial_frame(trial)
    for i, c in enumerate("wxyz"):
        df[f"q{c}"] = q_world[:, i]
    df.to_csv(tmp_path / "rec" / "walk.csv", index=False)
    catalogue(tmp_path, table_files.CSV_OPTIONS.replace('frame = "ENU"', f'frame = "{frame}"'))
    got = get_dataset("mine").load_trial("walk")
    assert got.ref_frame == "z-up, arbitrary heading" and not got.heading_valid
    assert got.meta["reference"]["source"].endswith(f"(xyzw, sensor_to_earth, {frame})")
    tilt = lambda q: Q.rotate(Q.conj(q), np.array([0.0, 0.0, 1.0]))   # the vertical in the sensor frame
    np.testing.assert_allclose(tilt(got.quat_ref), tilt(trial.quat_ref), atol=1e-6)
    est = get_estimator("vqf9d")
    q = est.estimate(got)
    mine, enu = evaluate(got, q, estimator=est), evaluate(trial, q, estimator=est)
    assert mine["inclination"] == pytest.approx(enu["inclination"], abs=1e-4)
    assert mine["total_aligned"] == pytest.approx(enu["total_aligned"], abs=1e-3)
    assert mine["heading"] is None and mine["total"] is None and enu["total"] is not None


def test_axes_remap_rotates_the_sensors_into_the_reference_frame(tmp_path, trial):
    """A sensor mounted with x and y swapped and z down: ``axes = ["y", "x", "-z"]`` undoes it."""
    df = table_files.trial_frame(trial)
    for s in ("acc", "gyr", "mag"):
        x, y, z = df[f"{s}_x"].copy(), df[f"{s}_y"].copy(), df[f"{s}_z"].copy()
        df[f"{s}_x"], df[f"{s}_y"], df[f"{s}_z"] = y, x, -z
    df.to_csv(tmp_path / "rec" / "walk.csv", index=False)
    catalogue(tmp_path, table_files.CSV_OPTIONS + '\naxes = ["y", "x", "-z"]')
    assert_same(get_dataset("mine").load_trial("walk"), trial)


def test_axes_remap_proper_rotation(tmp_path, trial):
    """The file's axes are the body's turned 90° about z (file x = body y, file y = −body x)."""
    df = table_files.trial_frame(trial)
    for s in ("acc", "gyr", "mag"):
        x, y = df[f"{s}_x"].copy(), df[f"{s}_y"].copy()
        df[f"{s}_x"], df[f"{s}_y"] = y, -x
    df.to_csv(tmp_path / "rec" / "walk.csv", index=False)
    catalogue(tmp_path, table_files.CSV_OPTIONS + '\naxes = ["-y", "x", "z"]')
    assert_same(get_dataset("mine").load_trial("walk"), trial)
    catalogue(tmp_path, table_files.CSV_OPTIONS + '\naxes = ["y", "x", "z"]')
    with pytest.raises(UsageError, match=r"mine\.options.*mirror image"):
        get_dataset("mine")
    catalogue(tmp_path, table_files.CSV_OPTIONS + '\naxes = ["x", "x", "z"]')
    with pytest.raises(UsageError, match="each of x, y, z must appear once"):
        get_dataset("mine")


def test_empty_reference_cells_are_gaps_not_scored(tmp_path, trial):
    df = table_files.trial_frame(trial)
    df.loc[100:199, ["qx", "qy", "qz", "qw"]] = np.nan   # written as empty cells
    df.loc[300, "qy"] = np.nan                            # one empty cell makes the row a gap
    df.to_csv(tmp_path / "rec" / "walk.csv", index=False)
    assert ",,,," in (tmp_path / "rec" / "walk.csv").read_text()
    catalogue(tmp_path, table_files.CSV_OPTIONS)
    got = get_dataset("mine").load_trial("walk")
    gap = ~np.isfinite(got.quat_ref).all(axis=1)
    assert gap.sum() == 101 and gap[100:200].all() and gap[300]
    assert got.meta["reference"]["missing_rows"] == 101
    from imubench.core.metrics import evaluate
    est = np.where(gap[:, None], Q.identity(got.n), got.quat_ref)   # wrong only inside the gaps
    assert evaluate(got, est)["inclination"] < 1e-6


def test_missing_sensor_cell_is_an_error_naming_file_line_and_column_unless_dropped(tmp_path, trial):
    df = table_files.trial_frame(trial)
    df.loc[41, "gyr_y"] = np.nan
    df.loc[42:43, "acc_z"] = np.nan
    path = tmp_path / "rec" / "walk.csv"
    df.to_csv(path, index=False)
    catalogue(tmp_path, table_files.CSV_OPTIONS)
    with pytest.raises(DatasetFormatError, match=r"walk\.csv: field 'acc_z': empty or NaN sensor value on line 44 "
                                                 r"\(data row 43\); 2 such rows in acc"):
        get_dataset("mine").load_trial("walk")
    catalogue(tmp_path, table_files.CSV_OPTIONS + '\nfill = "drop"')
    got = get_dataset("mine").load_trial("walk")
    assert got.n == trial.n - 3 and got.meta["cleanup"] == {"nan_sensor_rows_dropped": 3}
    rep = verify_dataset("mine")[0]
    assert any(p.check == "cleanup" and "nan sensor rows dropped = 3" in p.message for p in rep.problems)


def test_non_numeric_cell_and_missing_column_are_named(tmp_path, trial):
    df = table_files.trial_frame(trial).astype({"gyr_x": object})
    df.loc[9, "gyr_x"] = "oops"
    df.to_csv(tmp_path / "rec" / "walk.csv", index=False)
    catalogue(tmp_path, table_files.CSV_OPTIONS)
    with pytest.raises(DatasetFormatError, match=r"field 'gyr_x': not a number: 'oops' on line 11"):
        get_dataset("mine").load_trial("walk")
    catalogue(tmp_path, table_files.CSV_OPTIONS.replace('"acc_z"', '"acc_w"'))
    with pytest.raises(DatasetFormatError, match=r"field 'acc_w': column missing \(found: time, acc_x"):
        get_dataset("mine").load_trial("walk")


def test_no_reference_still_loads_and_verifies(tmp_path, trial):
    catalogue(tmp_path, "\n".join(ln for ln in table_files.CSV_OPTIONS.splitlines()
                                   if not ln.startswith(("quat", "mask"))))
    table_files.trial_frame(trial).to_csv(tmp_path / "rec" / "walk.csv", index=False)
    got = get_dataset("mine").load_trial("walk")
    assert np.isnan(got.quat_ref).all() and "no quat columns" in got.meta["reference"]["source"]
    [rep] = verify_dataset("mine")
    assert rep.loaded and not rep.failed and any("no reference at all" in p.message for p in rep.problems)


@pytest.mark.parametrize("options,message", [
    ('files = "*.csv"\nacc = { columns = ["a", "b", "c"], unit = "g" }\ngyr = { columns = ["d", "e", "f"], '
     'unit = "rad/s" }', "give exactly one of time"),
    ('files = "*.csv"\nfs = 100.0\nacc = { columns = ["a", "b", "c"], unit = "mg" }\ngyr = { columns = ["d", "e", '
     '"f"], unit = "rad/s" }', r"acc.unit = 'mg'; valid: m/s2, g"),
    ('files = "*.csv"\nfs = 100.0\nacc = { columns = ["a", "b"], unit = "g" }\ngyr = { columns = ["d", "e", "f"], '
     'unit = "rad/s" }', r"acc.columns = \['a', 'b'\]: expected 3 column names"),
    ('files = "*.csv"\nfs = 100.0\nacc = { columns = ["a", "b", "c"], unit = "g" }\ngyr = { columns = ["d", "e", '
     '"f"], unit = "rad/s" }\nquat = { columns = ["w", "x", "y", "z"], frame = "NWU" }', "quat.frame = 'NWU'"),
    ('files = "*.csv"\nfs = 100.0\ngyr = { columns = ["d", "e", "f"], unit = "rad/s" }', "acc = .* is required"),
    ('files = "*.csv"\nfs = 100.0\nacc = { columns = ["a", "b", "c"], unit = "g" }\ngyr = { columns = ["d", "e", '
     '"f"], unit = "rad/s" }\nformat = "xlsx"', "format = 'xlsx'; valid: csv, tsv, parquet, hdf5, mat, npz"),
])
def test_bad_entries_name_the_catalogue_and_the_key(tmp_path, options, message):
    catalogue(tmp_path, options)
    with pytest.raises(UsageError, match=r"imubench\.toml \[datasets\.mine\.options\]: " + message):
        get_dataset("mine")


def test_unknown_option_and_duplicate_stems(tmp_path, trial):
    catalogue(tmp_path, table_files.CSV_OPTIONS + '\ncolumns = "x"')
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['columns'\]"):
        get_dataset("mine")
    catalogue(tmp_path, table_files.CSV_OPTIONS.replace('"*.csv"', '"**/*.csv"'))
    (tmp_path / "rec" / "a").mkdir()
    (tmp_path / "rec" / "b").mkdir()
    for sub in ("a", "b"):
        table_files.trial_frame(trial).to_csv(tmp_path / "rec" / sub / "walk.csv", index=False)
    with pytest.raises(DatasetFormatError, match="two files make trial 'walk'"):
        get_dataset("mine").trial_names()


def test_table_is_an_adapter_not_a_dataset(tmp_path):
    from imubench.datasets import list_datasets
    assert "table" not in list_datasets()
    with pytest.raises(UnknownNameError, match="unknown dataset 'table'"):
        get_dataset("table")
