"""Bad input gives a clear error naming file and field (or a recorded clean-up), never a crash deep
inside numpy and never a silently wrong trial."""
import json

import h5py
import numpy as np
import published_layouts as layouts
import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.core.names import UnknownNameError
from imubench.core.trial import TrialValidationError
from imubench.datasets import DataNotFoundError, DatasetFormatError, get_dataset, load_dataset

STEM = "07_undisturbed_fast_rotation_B"


@pytest.fixture(scope="module")
def m():
    return layouts.motion(100.0, 8.0, seed=11)


def broad_h5(tmp_path, m, **changes):
    path = layouts.write_broad(tmp_path / "broad", STEM, m, 100.0, "hdf5")
    if changes:
        with h5py.File(path, "r+") as f:
            for k, v in changes.items():
                del f[k]
                if v is not None:
                    f[k] = v
    return path


def load_broad(tmp_path, fmt=None):
    return get_dataset("broad", tmp_path).load_trial(STEM, fmt)


# -- HDF5 / .mat ---------------------------------------------------------------------------------------------
def test_truncated_hdf5(tmp_path, m):
    path = broad_h5(tmp_path, m)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetFormatError, match=rf"{STEM}\.hdf5: field '(file|imu_\w+|opt_quat|movement)'"):
        load_broad(tmp_path)


def test_hdf5_missing_key_and_bad_shapes(tmp_path, m):
    broad_h5(tmp_path, m, opt_quat=None)
    with pytest.raises(DatasetFormatError, match=r"field 'opt_quat': key missing \(file has: .*imu_acc"):
        load_broad(tmp_path)
    broad_h5(tmp_path, m, movement=np.ones(m.n - 3, bool))
    with pytest.raises(DatasetFormatError, match=rf"field 'movement': expected {m.n} values"):
        load_broad(tmp_path)
    broad_h5(tmp_path, m, imu_acc=m.acc[:, :2])
    with pytest.raises(DatasetFormatError, match=r"field 'imu_acc': expected shape"):
        load_broad(tmp_path)


def test_hdf5_nan_sensor_sample_and_non_unit_quaternion(tmp_path, m):
    gyr = m.gyr.copy()
    gyr[42, 1] = np.nan
    broad_h5(tmp_path, m, imu_gyr=gyr)
    with pytest.raises(DatasetFormatError, match=r"field 'imu_gyr': 1 non-finite samples \(first at row 42\)"):
        load_broad(tmp_path)
    q = m.q.copy()
    q[7] *= 1.1
    broad_h5(tmp_path, m, opt_quat=q)
    with pytest.raises(DatasetFormatError, match=r"field 'opt_quat': not a unit quaternion: \|q\| = 1.100000 at row 7"):
        load_broad(tmp_path)
    q = m.q.copy()
    q[9, 2] = np.nan
    broad_h5(tmp_path, m, opt_quat=q)
    with pytest.raises(DatasetFormatError, match=r"field 'opt_quat': 1 rows are partly NaN \(first at row 9\)"):
        load_broad(tmp_path)


def test_corrupted_truncated_and_empty_mat(tmp_path, m):
    path = layouts.write_broad(tmp_path / "broad", STEM, m, 100.0, "mat")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(DatasetFormatError,
                       match=rf"{STEM}\.mat: field '(file|imu_\w+|opt_quat|movement|sampling_rate)'"):
        load_broad(tmp_path, "mat")
    path.write_bytes(b"MATLAB 5.0 MAT-file" + bytes(range(256)) * 4)
    with pytest.raises(DatasetFormatError, match=rf"{STEM}\.mat: field"):
        load_broad(tmp_path, "mat")
    path.write_bytes(b"")
    with pytest.raises(DatasetFormatError, match=r"field 'file': empty file"):
        load_broad(tmp_path, "mat")


def test_mat_missing_variable(tmp_path, m):
    import scipy.io
    path = layouts.write_broad(tmp_path / "broad", STEM, m, 100.0, "mat")
    mat = scipy.io.loadmat(path)
    scipy.io.savemat(path, {k: v for k, v in mat.items() if not k.startswith("__") and k != "sampling_rate"})
    with pytest.raises(DatasetFormatError, match=r"field 'sampling_rate': variable missing"):
        load_broad(tmp_path, "mat")


def test_sensor_units_mixup_is_caught_by_trial_validation(tmp_path, m):
    broad_h5(tmp_path, m, imu_acc=m.acc / 9.81)          # acc in g instead of m/s²
    with pytest.raises(TrialValidationError, match=r"broad/07_.*field 'acc'.*in g\?"):
        load_broad(tmp_path)


# -- data root and names ----------------------------------------------------------------------------------------
def test_wrong_data_root_and_unknown_trial(tmp_path, m):
    with pytest.raises(DataNotFoundError, match=r"dataset 'broad': folder not found: .*nowhere/broad"):
        get_dataset("broad", tmp_path / "nowhere").trial_names()
    with pytest.raises(DataNotFoundError, match=r"repoimu.*folder not found"):
        load_dataset("repoimu:test", data_root=tmp_path / "nowhere")
    broad_h5(tmp_path, m)
    with pytest.raises(UnknownNameError, match=r"unknown broad trial '07_undisturbed_fast_rotation'.*Did you mean"):
        get_dataset("broad", tmp_path).load_trial("07_undisturbed_fast_rotation")
    (tmp_path / "euroc" / "V1_01_easy" / "mav0" / "imu0").mkdir(parents=True)
    layouts.write_imu0(tmp_path / "euroc" / "V1_01_easy", m)
    with pytest.raises(DataNotFoundError, match=r"euroc ground truth: file not found: .*state_groundtruth_estimate0"):
        get_dataset("euroc", tmp_path).load_trial("V1_01_easy")


def test_bad_options_and_splits_are_reported(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"dataset 'repoimu': unknown option\(s\) \['align'\]"):
        get_dataset("repoimu", tmp_path).with_options(align=False)
    cfg = tmp_path / "datasets.toml"
    cfg.write_text('[datasets.broad]\npath = "broad"\n[datasets.broad.splits]\ntrain = [1]\ntest = "not training"\n')
    monkeypatch.setenv("IMUBENCH_DATASETS_TOML", str(cfg))
    from imubench.datasets import config
    config._read.cache_clear()
    (tmp_path / "broad" / "data_hdf5").mkdir(parents=True)
    try:
        with pytest.raises(ValueError, match=r"test = 'not training': expected \"not OTHER\""):
            get_dataset("broad", tmp_path).splits()
    finally:
        config._read.cache_clear()


# -- CSV: RepoIMU ------------------------------------------------------------------------------------------------
def repo_file(tmp_path, m, name="TStick_Test09_Trial2"):
    return layouts.write_repoimu_tstick(tmp_path / "repoimu", name, m, layouts.rotation((1, 0, 0), 2.0))


def load_repo(tmp_path, name="TStick_Test09_Trial2"):
    return get_dataset("repoimu", tmp_path).load_trial(name)


def edit_line(path, line_no, fn):
    lines = path.read_text().splitlines(keepends=True)
    lines[line_no - 1] = fn(lines[line_no - 1])
    path.write_text("".join(lines))


def test_csv_empty_file_and_header_missing_column(tmp_path, m):
    path = repo_file(tmp_path, m)
    path.write_text("")
    with pytest.raises(DatasetFormatError, match=r"TStick_Test09_Trial2.csv: field 'file': not a text file|empty"):
        load_repo(tmp_path)
    path = repo_file(tmp_path, m)
    edit_line(path, 1, lambda s: s.replace("IMU Magnetometer", "IMU Temperature"))
    with pytest.raises(DatasetFormatError, match=r"field 'IMU Magnetometer': column group missing"):
        load_repo(tmp_path)


def test_csv_missing_column_non_numeric_and_nan_cell(tmp_path, m):
    path = repo_file(tmp_path, m)
    text = path.read_text().splitlines(keepends=True)
    path.write_text("".join(text[:2] + [";".join(ln.split(";")[:13]) + ";\n" for ln in text[2:]]))
    with pytest.raises(DatasetFormatError, match=r"field 'mz': column missing: expected 14 columns"):
        load_repo(tmp_path)
    path = repo_file(tmp_path, m)
    edit_line(path, 40, lambda s: s.replace(s.split(";")[6], "9.8O1", 1))
    with pytest.raises(DatasetFormatError, match=r"field 'ay': not a number: '9.8O1' on line 40"):
        load_repo(tmp_path)
    path = repo_file(tmp_path, m)
    edit_line(path, 55, lambda s: ";".join(v if i != 9 else "" for i, v in enumerate(s.split(";"))))
    with pytest.raises(DatasetFormatError, match=r"field 'gy': missing or NaN value on line 55"):
        load_repo(tmp_path)
    path = repo_file(tmp_path, m)
    edit_line(path, 56, lambda s: ";".join(v if i != 9 else "nan" for i, v in enumerate(s.split(";"))))
    with pytest.raises(DatasetFormatError, match=r"field 'gy': missing or NaN value on line 56"):
        load_repo(tmp_path)


def test_csv_timestamps_backwards_and_duplicate_with_different_data(tmp_path, m):
    path = repo_file(tmp_path, m)
    lines = path.read_text().splitlines(keepends=True)
    lines[20], lines[21] = lines[21], lines[20]
    path.write_text("".join(lines))
    with pytest.raises(DatasetFormatError, match=r"field 'Time \(s\)': timestamp goes backwards at row 22"):
        load_repo(tmp_path)
    path = repo_file(tmp_path, m)
    lines = path.read_text().splitlines(keepends=True)
    t = lines[700].split(";")[0]                             # in the motion phase: rows differ
    lines[701] = t + ";" + lines[701].split(";", 1)[1]
    path.write_text("".join(lines))
    with pytest.raises(DatasetFormatError, match=r"duplicate timestamp with different data at row 702"):
        load_repo(tmp_path)


def test_csv_exact_duplicate_row_and_truncation_are_recorded_cleanups(tmp_path, m):
    path = repo_file(tmp_path, m)
    good = load_repo(tmp_path)
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:100] + [lines[99]] + lines[100:]))
    tr = load_repo(tmp_path)
    assert tr.meta["cleanup"]["exact_duplicate_rows_dropped"] == 1
    assert np.array_equal(tr.gyr, good.gyr) and np.allclose(tr.quat_ref, good.quat_ref, equal_nan=True)
    text = "".join(lines)
    path.write_text(text[: len(text) - 25])                 # cut inside the last line
    tr = load_repo(tmp_path)
    assert tr.meta["cleanup"]["unterminated_last_line_dropped"] == 1
    assert tr.n == good.n - 1 and np.array_equal(tr.gyr, good.gyr[:-1])


def test_csv_zero_quaternion_rows_are_missing_not_identity(tmp_path, m):
    path = repo_file(tmp_path, m)
    for ln in range(300, 310):
        edit_line(path, ln, lambda s: ";".join(v if i not in (1, 2, 3, 4) else "0" for i, v in enumerate(s.split(";"))))
    tr = load_repo(tmp_path)
    assert np.isnan(tr.quat_ref[297:307]).all() and not tr.eval_mask[297:307].any()
    assert tr.meta["reference"]["zero_rows"] == 10


# -- CSV: EuRoC / OxIOD --------------------------------------------------------------------------------------------
def test_euroc_header_column_missing_and_non_integer_timestamp(tmp_path, m):
    seq = tmp_path / "euroc" / "V2_01_easy"
    path = layouts.write_imu0(seq, m)
    layouts.write_euroc_gt(seq, m)
    edit_line(path, 1, lambda s: s.replace("w_RS_S_y", "w_RS_S_v"))
    with pytest.raises(DatasetFormatError, match=r"imu0/data.csv: field 'w_RS_S_y': column missing from the header"):
        get_dataset("euroc", tmp_path).load_trial("V2_01_easy")
    path = layouts.write_imu0(seq, m)
    edit_line(path, 5, lambda s: s.replace(s.split(",")[0], "1.403636579e18", 1))
    with pytest.raises(DatasetFormatError, match=r"field 'timestamp': not an integer: '1.403636579e18' on line 5"):
        get_dataset("euroc", tmp_path).load_trial("V2_01_easy")


def test_oxiod_row_count_mismatch(tmp_path, m):
    imu, vi = layouts.write_oxiod(tmp_path / "oxiod", "handheld", "data1", 1, m, layouts.rotation((0, 0, 1), 90))
    vi.write_text("".join(vi.read_text().splitlines(keepends=True)[:-10]))
    with pytest.raises(DatasetFormatError, match=r"vi1.csv: field 'rows': .* syn/ files must pair row by row"):
        get_dataset("oxiod", tmp_path).load_trial("handheld_data1_imu1")


def test_ronin_missing_key_and_bad_info(tmp_path, m):
    # pose/ekf_ori is optional (the dataset's README); the reference the authors test with is not
    path = layouts.write_ronin(tmp_path / "ronin", "train_dataset_1", "a001_1", m)
    with h5py.File(path, "r+") as f:
        del f["synced/game_rv"]
    with pytest.raises(DatasetFormatError, match=r"data.hdf5: field 'synced/game_rv': key missing"):
        get_dataset("ronin", tmp_path).load_trial("a001_1")
    layouts.write_ronin(tmp_path / "ronin", "train_dataset_1", "a001_1", m)
    info = json.loads((path.parent / "info.json").read_text())
    (path.parent / "info.json").write_text(json.dumps({**info, "start_frame": 10**7}))
    with pytest.raises(DatasetFormatError, match=r"info.json: field 'start_frame'"):
        get_dataset("ronin", tmp_path).load_trial("a001_1")


# -- verify --------------------------------------------------------------------------------------------------------
def test_verify_exits_1_when_a_trial_cannot_be_loaded(tmp_path, m):
    repo_file(tmp_path, m, "TStick_Test08_Trial3")
    bad = repo_file(tmp_path, m, "TStick_Test09_Trial1")
    edit_line(bad, 10, lambda s: "x" + s)
    res = CliRunner().invoke(main, ["datasets", "verify", "repoimu", "--data-root", str(tmp_path)],
                             env={"COLUMNS": "250"})
    assert res.exit_code == 1, res.output
    out = " ".join(res.output.split())
    assert "1 trial(s) failed: TStick_Test09_Trial1" in out and "not a number" in out


def test_verify_flags_a_modified_published_file(tmp_path, m):
    repo_file(tmp_path, m, "TStick_Test02_Trial1")          # same path as a published file, other bytes
    res = CliRunner().invoke(main, ["datasets", "verify", "repoimu", "--data-root", str(tmp_path)],
                             env={"COLUMNS": "250"})
    assert res.exit_code == 1 and "differs from the published" in " ".join(res.output.split())
    res = CliRunner().invoke(main, ["datasets", "verify", "repoimu", "--data-root", str(tmp_path), "--no-checksums"])
    assert res.exit_code == 0, res.output
