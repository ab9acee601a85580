"""The run-directory schema: one definition of the files, the columns and how a cell is read."""
import math

import numpy as np
import pandas as pd
import pytest

from imubench.core.metrics import METRICS
from imubench.runner import rundir


def test_columns_cover_every_metric_in_order_and_are_unique():
    names = rundir.COLUMN_NAMES
    assert len(set(names)) == len(names)
    assert [n for n in names if n in METRICS] == list(METRICS)
    assert names[:5] == ("dataset", "trial", "transform", "estimator", "status")


def test_order_columns_puts_known_columns_first_and_keeps_extras():
    df = pd.DataFrame({"extra": [1], "job_id": ["j"], "dataset": ["d"], "status": ["ok"]})
    assert list(rundir.order_columns(df).columns) == ["dataset", "status", "job_id", "extra"]


@pytest.mark.parametrize("value, expected", [(True, True), ("True", True), (" yes ", True), ("1", True), (1, True),
                                             (False, False), ("False", False), ("0", False), (None, False),
                                             (math.nan, False), (np.bool_(True), True)])
def test_read_bool_reads_csv_and_parquet_cells_alike(value, expected):
    assert rundir.read_bool(value) is expected


def test_tag_list():
    assert rundir.tag_list("a, b,,c") == ["a", "b", "c"]
    assert rundir.tag_list(np.array(["a", ""])) == ["a"]
    assert rundir.tag_list(math.nan) == [] and rundir.tag_list(None) == []


def test_cell_status():
    row = {"status": "ok", "inclination": 1.0, "total": 2.0, "estimates_heading": "False", "heading_valid": True}
    assert rundir.cell_status(row, "inclination") == "ok"
    assert rundir.cell_status(row, "total") == "na"  # a 6D estimator has no heading
    assert rundir.cell_status({**row, "estimates_heading": "True"}, "total") == "ok"
    assert rundir.cell_status({**row, "estimates_heading": True, "heading_valid": False}, "total") == "na"
    assert rundir.cell_status({**row, "inclination": math.nan}, "inclination") == "na"
    assert rundir.cell_status({**row, "status": "failed"}, "inclination") == "failed"


def test_metrics_and_manifest_round_trip(tmp_path):
    df = pd.DataFrame({"dataset": ["d"], "trial": ["t"], "status": ["ok"], "inclination": [1.5]})
    rundir.write_metrics(tmp_path, df)
    rundir.write_manifest(tmp_path, {"run_id": "r", "n_jobs": 1})
    rundir.write_jobs(tmp_path, [{"job_id": "a"}, {"job_id": "b"}])
    back, manifest = rundir.read_run(tmp_path)
    pd.testing.assert_frame_equal(back, df)
    assert manifest == {"run_id": "r", "n_jobs": 1}
    assert (tmp_path / rundir.JOBS).read_text() == '{"job_id": "a"}\n{"job_id": "b"}\n'
    (tmp_path / rundir.METRICS_PARQUET).unlink()
    pd.testing.assert_frame_equal(rundir.read_metrics(tmp_path), df)  # the CSV alone reads the same
    with pytest.raises(FileNotFoundError, match="not a finished imubench run"):
        rundir.read_metrics(tmp_path / "nothing")
    assert rundir.estimate_path(tmp_path, "d", "t", "j") == tmp_path / "estimates" / "d" / "t" / "j.npz"
