"""The bad-data matrix (issue 14 §4): every damaged trial is caught by physics, no checksum needed.

Each case is a published file damaged by a generator of ``bad_data`` (from a fixture, and from the
real BROAD / RepoIMU file when ../shared/data exists): ``imubench datasets verify --no-checksums``
exits 1 naming the check, and ``imubench run`` fails the jobs with the reason (or prints the
warning and scores the trial). The genuine real trials raise no alarm (the thresholds' margins on
them are in docs/datasets.md).
"""
import json
import re

import bad_data
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.core import quat as Q
from imubench.datasets import DatasetFormatError, consistency, get_dataset

#: case -> (dataset, the check or load error verify names, what run does: "fails" / "warns")
MATRIX = {
    ("broad", "zero_gyro"): ("gyro_flat", "fails"),
    ("broad", "conjugated"): ("gyro_rate_direction", "fails"),
    ("broad", "xyzw"): ("gyro_rate_direction", "fails"),
    ("broad", "sampling_rate"): ("gyro_rate_scale", "fails"),
    ("broad", "acc_spike"): ("acc_spikes", "warns"),
    ("broad", "mag_spike"): ("mag_spikes", "warns"),
    ("broad", "zero_length"): ("field 'imu_gyr': no samples", "fails"),
    ("repoimu", "zero_gyro"): ("gyro_flat", "fails"),
    ("repoimu", "gyro_deg_s"): ("gyro_rate_scale", "fails"),
    ("repoimu", "time_ms"): ("gyro_rate_scale", "fails"),
    ("repoimu", "gap_30s"): ("time_gaps", "fails"),
    ("repoimu", "extra_field_first_row"): ("line 3 has 15 fields, expected 14 (an extra value", "fails"),
    ("repoimu", "extra_field_inside"): ("Expected 14 fields in line", "fails"),
}
HINTS = {"gyro_deg_s": "the gyroscope is in deg/s", "time_ms": "time is in ms",
         "sampling_rate": "a wrong sampling_rate attribute", "conjugated": "reference conjugated"}


@pytest.fixture(params=["fixture", "real"])
def source(request):
    """None: the generators start from fixtures; else the real data root (skipped when absent)."""
    if request.param == "fixture":
        return None
    return request.getfixturevalue("shared_data")


def _make(tmp_path, dataset, case, source):
    (bad_data.broad_copy if dataset == "broad" else bad_data.repoimu_copy)(tmp_path, case, source)


def _squeeze(text: str) -> str:
    return re.sub(r"[\s\u2500-\u257f]", "", text)


def _verify(tmp_path, dataset):
    res = CliRunner().invoke(main, ["datasets", "verify", dataset, "--data-root", str(tmp_path), "--no-checksums"],
                             env={"COLUMNS": "400"})
    return res.exit_code, " ".join(res.output.split())


def _run(tmp_path, dataset, estimators="gyro"):
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["run", "-e", estimators, "-d", dataset, "--data-root", str(tmp_path), "--out",
                                    str(out), "--executor", "serial", "--no-cache"], env={"COLUMNS": "400"})
    return res, " ".join(res.output.split()), out


@pytest.mark.parametrize("dataset,case", list(MATRIX))
def test_bad_data_matrix_verify_exits_1_naming_the_check(tmp_path, dataset, case, source):
    _make(tmp_path, dataset, case, source)
    check, _ = MATRIX[dataset, case]
    code, out = _verify(tmp_path, dataset)
    assert code == 1, out
    # a table cell may wrap at any width: compare without spaces and box-drawing characters
    assert _squeeze(check) in _squeeze(out) and "1 trial(s) failed" in out
    if case in HINTS and check.startswith("gyro_rate"):
        assert HINTS[case] in out


@pytest.mark.parametrize("dataset,case", [k for k, v in MATRIX.items() if "_" in v[0] and " " not in v[0]])
def test_bad_data_matrix_run_fails_the_job_or_prints_the_warning(tmp_path, dataset, case, source):
    _make(tmp_path, dataset, case, source)
    check, action = MATRIX[dataset, case]
    res, out, run_dir = _run(tmp_path, dataset)
    df = pd.read_csv(run_dir / "metrics.csv")
    assert check in str(df["data_warnings"].iloc[0])
    assert f"data warning {dataset}/" in out and check in out
    if action == "fails":
        assert res.exit_code == 3, out
        assert (df["status"] == "failed").all() and f"data check {check} failed" in df["error"].iloc[0]
    else:
        assert res.exit_code == 0, out
        assert (df["status"] == "ok").all()
        rep = CliRunner().invoke(main, ["report", str(run_dir), "--format", "markdown", "--no-plots"])
        stem = bad_data.BROAD_STEM if dataset == "broad" else bad_data.REPO_NAME
        assert rep.exit_code == 0 and f"data warning, {stem}: {check}" in rep.output


def test_good_copies_raise_no_alarm_and_run_clean(tmp_path, source):
    for dataset in ("broad", "repoimu"):
        _make(tmp_path, dataset, "good", source)
        code, out = _verify(tmp_path, dataset)
        assert code == 0 and "0 with warnings" in out, out
    res, out, run_dir = _run(tmp_path, "broad")
    assert res.exit_code == 0 and "data warning" not in out, out
    assert pd.read_csv(run_dir / "metrics.csv")["data_warnings"].isna().all()


def test_a_flat_magnetometer_fails_only_9d_jobs(tmp_path):
    path = bad_data.broad_copy(tmp_path, "good")
    import h5py
    with h5py.File(path, "r+") as f:
        mag = f["imu_mag"][()]
        del f["imu_mag"]
        f["imu_mag"] = np.tile(mag[:1], (len(mag), 1))
    res, out, run_dir = _run(tmp_path, "broad", "gyro,cf9d")
    df = pd.read_csv(run_dir / "metrics.csv").set_index("estimator")
    assert res.exit_code == 3
    assert df.loc["gyro", "status"] == "ok" and df.loc["cf9d", "status"] == "failed"
    assert "data check mag_flat failed" in df.loc["cf9d", "error"]


def test_trials_json_that_is_a_list_is_a_named_error(tmp_path):
    bad_data.broad_copy(tmp_path, "good")
    trials = tmp_path / "broad" / "trials.json"
    stem = bad_data.BROAD_STEM
    for text, field in (("[1, 2]", "trials"), ('{"trials": [1, 2]}', "trials"),
                        (json.dumps({"trials": {stem: ["rotation"]}}), f"trials.{stem}"),
                        (json.dumps({"trials": {stem: {"groups": "rotation"}}}), f"trials.{stem}.groups")):
        trials.write_text(text)
        with pytest.raises(DatasetFormatError, match=rf"trials.json: field '{field}': (not a BROAD trials.json: )?"
                                                     "expected"):
            get_dataset("broad", tmp_path).load_trial(bad_data.BROAD_STEM)
    code, out = _verify(tmp_path, "broad")
    assert code == 1 and "DatasetFormatError" in out and "trials.json" in out


# -- the checks as a plain function over a Trial -------------------------------------------------------------
def test_checks_are_a_plain_function_over_a_trial(synthetic_trials):
    tr = synthetic_trials[4]                                   # fast_rotation_200hz
    assert consistency.check_physics(tr) == []
    cases = {
        "gyro_rate_scale": tr.replace(gyr=np.degrees(tr.gyr) / 10),   # 5.73 × too large: a wrong scale
        "gyro_rate_direction": tr.replace(quat_ref=Q.conj(tr.quat_ref)),
        "sample_rate": tr.replace(t=tr.t * 1000, fs=tr.fs / 1000),
        "gravity_at_rest": tr.replace(acc=tr.acc * 1.2),
        "acc_flat": tr.replace(acc=np.tile([0.0, 0.0, 9.81], (tr.n, 1))),
    }
    for check, bad in cases.items():
        found = consistency.check_physics(bad)
        assert check in [f.check for f in found], (check, found)
    annotated = consistency.annotate(cases["gyro_rate_direction"])
    assert annotated.meta["data_checks"]["findings"][0]["check"] == "gyro_rate_direction"
    assert "gyro_rate_direction" in consistency.blocking_reason(annotated, uses_mag=False)
    assert consistency.blocking_reason(consistency.annotate(tr),
                                       uses_mag=True) is None and consistency.data_warnings(tr) == ""


# -- real data: no false alarm, and the margins ----------------------------------------------------------------
@pytest.mark.parametrize("dataset", ["repoimu", "euroc", "oxiod"])
def test_real_trials_raise_no_false_alarm(shared_data, dataset):
    """Every local trial passes every physical check (BROAD: test_verify_broad_cli_passes); the
    measured extremes stay inside the thresholds by the margins docs/datasets.md states."""
    adapter = get_dataset(dataset, shared_data)
    if not adapter.is_present():
        pytest.skip(f"{dataset} not under {shared_data}")
    for name in adapter.trials():
        tr = adapter.load_trial(name)
        m = consistency.physics_measures(tr)
        assert consistency.physics_findings(tr, m) == [], name
        assert 1 / 1.1 < m["rate_ratio"] < 1.1 and m["rate_residual"] < 0.7, (name, m)
        assert abs(m["rest_gravity_m_s2"] / 9.81 - 1) < 0.02 and m["gravity_direction_deg"] < 5, (name, m)
        assert m["longest_gap_s"] < 0.1 and m["acc_max_m_s2"] < 200, (name, m)
