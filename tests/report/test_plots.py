"""Figures: boxplot statistics, stable colours, error-over-time numbers, `imubench plot`."""
import numpy as np
import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.datasets import get_dataset
from imubench.report import build_tables, colour_map
from imubench.report.plots import _runs, boxplot_figure, error_series, timeseries_figure
from imubench.report.timeseries import load_estimates


def test_boxes_show_median_quartiles_and_whiskers(metrics):
    (t,) = build_tables(metrics, "inclination")
    fig, boxes = boxplot_figure(t)
    assert [b["estimator"] for b in boxes] == ["gyro", "acc", "madgwick", "madgwick9d"]
    for b in boxes:
        x = metrics.loc[metrics.estimator == b["estimator"], "inclination"].to_numpy()
        q1, med, q3 = np.percentile(x, [25, 50, 75])
        assert b["parts"]["medians"].get_ydata()[0] == pytest.approx(med)
        lo, hi = (w.get_ydata()[1] for w in b["parts"]["whiskers"])
        iqr = q3 - q1
        assert lo == pytest.approx(x[x >= q1 - 1.5 * iqr].min()) and hi == pytest.approx(x[x <= q3 + 1.5 * iqr].max())
        fl = b["parts"]["fliers"].get_ydata()
        assert sorted(fl) == sorted(x[(x < q1 - 1.5 * iqr) | (x > q3 + 1.5 * iqr)])
    assert "synthetic" in fig.axes[0].get_title()


def test_heading_boxplot_leaves_out_6d(metrics):
    (t,) = build_tables(metrics, "heading")
    fig, boxes = boxplot_figure(t)
    assert [b["estimator"] for b in boxes] == ["madgwick9d"]
    assert "not shown (n/a or failed): gyro, acc, madgwick" in " ".join(x.get_text() for x in fig.texts)


def test_grouped_boxplot_has_one_box_per_group_and_estimator(metrics):
    (t,) = build_tables(metrics, "inclination", by="group")
    fig, boxes = boxplot_figure(t, by_group=True)
    assert len(boxes) == 3 * 4
    rot = [b for b in boxes if b["group"] == "rotation" and b["estimator"] == "gyro"][0]
    assert len(rot["values"]) == 3
    labels = [x.get_text() for x in fig.axes[0].get_xticklabels()]
    assert labels == ["static (1)", "rotation (3)", "combined (1)"]


def test_colours_stable_and_distinct():
    labels = [f"est{i}" for i in range(12)]
    a, b = colour_map(labels), colour_map(list(reversed(labels)))
    assert a == b and len(set(a.values())) == 12
    assert colour_map(["madgwick", "vqf"])["madgwick"] == colour_map(["vqf", "madgwick"])["madgwick"]


def test_runs_of_a_mask():
    assert _runs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 3), (4, 5)] and _runs(np.zeros(3, bool)) == []


def test_error_series_reproduces_the_metrics(run_dir, metrics):
    trial = get_dataset("synthetic").load_trial("combined_100hz")
    rows = metrics[metrics.trial == "combined_100hz"]
    est, _ = load_estimates(run_dir, rows)
    mask = trial.eval_mask
    for label, metric in (("madgwick", "inclination"), ("gyro", "total_aligned"), ("acc", "total_yawfree"),
                          ("madgwick9d", "heading"), ("madgwick9d", "total")):
        e = error_series(trial, est[label], metric)
        want = rows.loc[rows.estimator == label, metric].iloc[0]
        assert np.sqrt(np.mean(e[mask] ** 2)) == pytest.approx(want, rel=1e-9), (label, metric)
    fig = timeseries_figure(trial, est, "inclination", rmse={k: float(rows.loc[rows.estimator == k, "inclination"]
                                                                        .iloc[0]) for k in est})
    legend = [x.get_text() for x in fig.axes[0].get_legend().get_texts()]
    assert f"madgwick (RMSE {rows.loc[rows.estimator == 'madgwick', 'inclination'].iloc[0]:.2f}°)" in legend
    assert "evaluated samples (eval_mask)" in legend


def test_plot_command_trial_and_formats(run_dir, tmp_path):
    runner = CliRunner()
    res = runner.invoke(main, ["plot", str(run_dir), "--trial", "rotation_with_breaks_100hz"])
    assert res.exit_code == 0, res.output
    png = run_dir / "timeseries_synthetic_rotation_with_breaks_100hz_inclination.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = tmp_path / "h.svg"
    res = runner.invoke(main, ["plot", str(run_dir), "--trial", "combined_100hz", "--metric", "heading",
                               "-o", str(svg)])
    assert res.exit_code == 0, res.output
    text = svg.read_text()
    assert "madgwick9d (RMSE" in text and "cannot observe heading" in text
    pdf = tmp_path / "b.pdf"
    res = runner.invoke(main, ["plot", str(run_dir), "--by-group", "-o", str(pdf)])
    assert res.exit_code == 0 and pdf.read_bytes()[:5] == b"%PDF-"


def test_plot_command_errors(run_dir, tmp_path):
    runner = CliRunner()
    res = runner.invoke(main, ["plot", str(run_dir), "--trial", "nope"])
    assert res.exit_code == 2 and "not in" in res.output
    res = runner.invoke(main, ["plot", str(run_dir), "--trial", "combined_100hz", "-e", "zzz"])
    assert res.exit_code == 2 and "zzz" in res.output
    bare = tmp_path / "bare"
    assert runner.invoke(main, ["run", "-e", "gyro", "-d", "synthetic", "-t", "combined_100hz", "--out", str(bare),
                                "--executor", "serial", "-q"]).exit_code == 0
    res = runner.invoke(main, ["plot", str(bare), "--trial", "combined_100hz"])
    assert res.exit_code == 2 and "--save-estimates" in res.output
