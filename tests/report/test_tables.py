"""Tables from a metrics frame: values, best per row, n/a, dagger, failures, averages, formats."""
import json

import numpy as np
import pandas as pd
import pytest

from imubench.report import FORMATS, build_tables, render


@pytest.fixture
def frame():
    rows = []
    for trial, vals in (("t1", (1.0, 2.0)), ("t2", (3.0, 1.5))):
        for est, v, heading, seen in (("a", vals[0], False, False), ("b9d", vals[1], True, trial == "t1")):
            rows.append(dict(dataset="ds", trial=trial, estimator=est, status="ok", total=v + 10, heading=v + 5,
                             inclination=v, total_aligned=v, total_yawfree=v, estimates_heading=heading,
                             heading_valid=True, seen_in_training=seen, causal=True, lookahead_samples=0,
                             tuning="defaults", family="classical", params="{}"))
    rows.append(dict(rows[-1], trial="t3", status="failed", inclination=np.nan))
    rows.append(dict(rows[0], trial="t3", inclination=0.5))
    return pd.DataFrame(rows)


def test_values_best_average_and_marks(frame):
    (t,) = build_tables(frame, "inclination")
    assert t.rows == ["t1", "t2", "t3"] and t.columns == ["a", "b9d"]
    assert list(t.best()) == [0, 1, 0]
    assert t.cell_text(0, 1) == "2.00†" and t.cell_text(2, 1) == "failed"
    avg = t.averages()
    assert avg[0] == pytest.approx(1.5) and np.isnan(avg[1])  # a failed cell makes the average n/a


def test_heading_metric_is_na_for_6d(frame):
    (t,) = build_tables(frame, "heading")
    assert t.cell_text(0, 0) == "n/a" and t.cell_text(0, 1) == "7.00†"


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_has_the_numbers(frame, fmt):
    text = render(build_tables(frame, "inclination"), fmt)
    assert "3.00" in text or "3.0" in text
    if fmt == "json":
        data = json.loads(text)
        assert data[0]["rows"][1]["cells"]["a"]["value"] == 3.0
        assert data[0]["rows"][0]["cells"]["b9d"]["seen_in_training"] is True
    if fmt == "latex":
        assert "\\textbf{1.00}" in text and "$^\\dagger$" in text and "\\bottomrule" in text
    if fmt in ("markdown", "github"):
        assert "**1.00**" in text


def test_unknown_metric():
    with pytest.raises(ValueError, match="valid metrics"):
        build_tables(pd.DataFrame({"dataset": []}), "nope")


# -- tables from a real run ---------------------------------------------------------------------
import os  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402

from imubench.report import trial_groups  # noqa: E402
from imubench.report.formats import latex_escape  # noqa: E402


def _value(df, trial, est, metric="inclination"):
    return float(df.loc[(df.trial == trial) & (df.estimator == est), metric].iloc[0])


def test_by_group_rows_are_means_of_their_trials(metrics):
    (t,) = build_tables(metrics, "inclination", by="group")
    assert t.rows == ["static (1)", "rotation (3)", "combined (1)"]
    j = t.columns.index("madgwick")
    rot = ["slow_rotation_100hz", "fast_rotation_200hz", "rotation_with_breaks_100hz"]
    assert t.values[1, j] == pytest.approx(np.mean([_value(metrics, r, "madgwick") for r in rot]))
    assert t.averages()[j] == pytest.approx(metrics.loc[metrics.estimator == "madgwick", "inclination"].mean())
    text = render([t], "markdown")
    assert "| rotation (3)" in text and f"{t.values[1, j]:.2f}" in text and "Groups:" in text


def test_by_tag_rows_overlap_and_average_counts_each_trial_once(metrics):
    (t,) = build_tables(metrics, "inclination", by="tag")
    assert "rotation (3)" in t.rows and "100hz (4)" in t.rows and "breaks (1)" in t.rows
    (sel,) = build_tables(metrics, "inclination", by="tag", tags=["slow", "fast"])
    assert sel.rows == ["slow (1)", "fast (1)"]
    j = sel.columns.index("gyro")
    assert sel.values[1, j] == pytest.approx(_value(metrics, "fast_rotation_200hz", "gyro"))
    assert sel.averages()[j] == pytest.approx(metrics.loc[metrics.estimator == "gyro", "inclination"].mean())
    with pytest.raises(ValueError, match="unknown tag"):
        build_tables(metrics, "inclination", by="tag", tags=["nope"])


def test_trial_groups_drops_common_tags_and_picks_depth():
    tags = {"a": ["all", "undisturbed", "rotation"], "b": ["all", "undisturbed", "translation"],
            "c": ["all", "disturbed", "tapping"], "d": ["all", "undisturbed", "rotation"]}
    groups, depth = trial_groups(tags)
    assert depth == 2 and groups["a"] == "undisturbed / rotation" and groups["c"] == "disturbed / tapping"
    groups, depth = trial_groups(tags, depth=1)
    assert groups == {"a": "undisturbed", "b": "undisturbed", "c": "disturbed", "d": "undisturbed"}


def test_heading_metrics_only_for_9d(metrics):
    (t,) = build_tables(metrics, "heading")
    i = t.rows.index("combined_100hz")
    assert t.cell_text(i, t.columns.index("madgwick")) == "n/a"
    want = _value(metrics, "combined_100hz", "madgwick9d", "heading")
    assert t.cell_text(i, t.columns.index("madgwick9d")) == f"{want:.2f}"
    assert np.isnan(t.averages()[t.columns.index("gyro")]) and "n/a: the metric needs heading" in " ".join(t.notes)


def test_ties_are_all_bold_and_average_row_is_highlighted(frame):
    f = frame.copy()
    f.loc[(f.trial == "t2"), "inclination"] = 1.5
    (t,) = build_tables(f, "inclination")
    md = render([t], "markdown")
    row = next(line for line in md.splitlines() if line.startswith("| t2"))
    assert row.count("**1.50**") == 2


def test_seen_in_training_dagger_footnote_and_unseen_average(leaky_run):
    _, df = leaky_run
    (t,) = build_tables(df, "inclination")
    j = t.columns.index("madgwick")
    assert t.cell_text(t.rows.index("combined_100hz"), j).endswith("†")
    labels = [label for label, _ in t.average_rows()]
    assert labels == ["Average", "Average, unseen trials"]
    unseen = df[(df.estimator == "madgwick") & ~df.seen_in_training]["inclination"].mean()
    assert t.averages(exclude_seen=True)[j] == pytest.approx(unseen)
    assert "madgwick (2 of 5 trials)" in " ".join(t.notes)
    assert "Average, unseen trials" in render([t], "markdown")
    assert "average_unseen" in json.loads(render([t], "json"))[0]


def test_lookahead_and_gains_statements():
    rows = [dict(dataset="ds", trial=f"t{i}", estimator=e, estimator_name=n, status="ok", inclination=1.0 + i,
                 total=1, heading=1, total_aligned=1, total_yawfree=1, estimates_heading=False, heading_valid=True,
                 seen_in_training=False, causal=c, lookahead_samples=la, tuning=tu, family=fam, fs=100.0, params="{}")
            for i in range(2)
            for e, n, c, la, tu, fam in (("net", "net", False, 50, "trained", "learned"),
                                         ("madgwick(beta=0.05)", "madgwick", True, 0, "reference defaults",
                                          "classical"))]
    (t,) = build_tables(pd.DataFrame(rows), "inclination")
    assert t.lookahead_text("net") == "50 (0.5 s)" and t.lookahead_text("madgwick(beta=0.05)") == "0 (causal)"
    assert t.tuning_text("madgwick(beta=0.05)") == "set for this run: beta=0.05 (class default: reference defaults)"
    notes = " ".join(t.notes)
    assert "(a) trained" in notes and "(b) set for this run: beta=0.05" in notes
    tex = render([t], "latex")
    assert "50 (0.5 s)" in tex and "{\\footnotesize look-ahead}" in tex


def test_latex_layout_like_the_paper(metrics):
    (t,) = build_tables(metrics, "inclination")
    tex = render([t], "latex")
    assert tex.count("\\begin{table*}[!ht]") == 1 and tex.rstrip().endswith("\\end{table*}")
    assert "\\begin{tabular}{lcccc}" in tex and tex.index("\\caption{") < tex.index("\\begin{tabular}")
    assert [tex.count(k) for k in ("\\toprule", "\\midrule", "\\bottomrule")] == [1, 2, 1]
    assert "\\textbf{Trial} & \\textbf{gyro} & \\textbf{acc} & \\textbf{madgwick} & \\textbf{madgwick9d} \\\\" in tex
    body = [line for line in tex.splitlines() if line.startswith("\\textbf{") and line.endswith("\\\\")]
    assert len(body) == 1 + 5 + 1           # header, trials, Average
    row = next(line for line in body if "slow\\_rotation\\_100hz" in line)
    assert f"{_value(metrics, 'slow_rotation_100hz', 'gyro'):.2f}" in row
    assert "2$\\cdot$acos$\\surd$(e\\_w$^2$+e\\_z$^2$)" in tex and "\\label{tab:synthetic-inclination}" in tex
    assert not re.search(r"[^\x00-\x7f]", tex), "LaTeX output must be ASCII (pdflatex-safe)"


def test_latex_escape():
    assert latex_escape("a_b 5% & β·x†") == r"a\_b 5\% \& $\beta$$\cdot$x$^\dagger$"
    assert latex_escape("naïve") == "naive"


def test_latex_compiles(metrics, leaky_run, tmp_path):
    """The tables compile with pdflatex and booktabs (skipped where pdflatex is absent, except in CI)."""
    exe = shutil.which("pdflatex")
    if exe is None:
        if os.environ.get("CI") == "true":
            pytest.fail("pdflatex missing in CI: `make latex` installs it")
        pytest.skip("pdflatex not installed (`make latex` installs texlive-latex-recommended)")
    _, leaky = leaky_run
    parts = [render(build_tables(metrics, m, by=b), "latex") for m, b in (("inclination", "trial"), ("total", "group"))]
    parts.append(render(build_tables(leaky, "inclination", by="tag"), "latex"))
    from imubench.report.stats import render_stats
    parts.append(render_stats(build_tables(metrics, "inclination")[0], "latex"))
    doc = ("\\documentclass{article}\n\\usepackage[T1]{fontenc}\n\\usepackage{booktabs}\n\\usepackage[margin=1.5cm]"
           "{geometry}\n\\begin{document}\n" + "\n\\clearpage\n".join(parts) + "\n\\end{document}\n")
    (tmp_path / "t.tex").write_text(doc)
    res = subprocess.run([exe, "-interaction=nonstopmode", "-halt-on-error", "t.tex"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout[-3000:]
    assert (tmp_path / "t.pdf").read_bytes()[:5] == b"%PDF-"


def test_format_mean_ci():
    from imubench.report.tables import format_mean_ci
    assert format_mean_ci(1.234, 1.0, 1.5) == "1.23 [1.00, 1.50]"
    assert format_mean_ci(1.234, 1.0, 1.5, seen=2) == "1.23 [1.00, 1.50]†"
    assert format_mean_ci(1.234, float("nan"), float("nan")) == "1.23"  # one trial: no CI
    assert format_mean_ci(float("nan"), float("nan"), float("nan")) == "failed"


def test_caption_counts_trials_in_good_english(metrics):
    one = metrics[metrics["trial"] == metrics["trial"].iloc[0]]
    assert "mean over the 1 trial" in build_tables(one, "inclination")[0].caption
    assert "1 trials" not in build_tables(one, "inclination")[0].caption
    n = metrics["trial"].nunique()
    assert f"mean over the {n} trials" in build_tables(metrics, "inclination")[0].caption
