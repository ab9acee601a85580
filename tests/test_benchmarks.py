"""The benchmark suite cannot rot: a one-repetition smoke run on tiny data (no timing asserts),
and the plain-numpy reference loop computes the same filter as the kernel it is compared with."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import imubench

REPO = Path(__file__).resolve().parents[1]


def test_numpy_loop_reference_is_the_same_madgwick():
    from benchmarks.bench_filters import numpy_loop_madgwick

    tr = imubench.load_dataset("synthetic", trials="slow_rotation_100hz")[0]
    n = 2000
    short = tr.replace(t=tr.t[:n], gyr=tr.gyr[:n], acc=tr.acc[:n], mag=tr.mag[:n], quat_ref=tr.quat_ref[:n],
                       eval_mask=tr.eval_mask[:n])
    ours = imubench.get_estimator("madgwick", q0=[1.0, 0.0, 0.0, 0.0]).estimate(short)
    ref = numpy_loop_madgwick(short.gyr, short.acc, 1.0 / short.fs)
    assert np.max(np.abs(np.abs(np.sum(ours * ref, axis=1)) - 1.0)) < 1e-12


def test_benchmark_smoke(tmp_path):
    out = tmp_path / "results.json"
    res = subprocess.run([sys.executable, "-m", "benchmarks", "--quick", "--out", str(out), "--docs", ""],
                         cwd=REPO, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    data = json.loads(out.read_text())
    assert data["quick"] is True and data["environment"]["machine"]["cores"]
    for name, bench in data["benchmarks"].items():
        assert bench["tables"], name
        for rows in bench["tables"].values():
            assert rows and all(isinstance(r, dict) for r in rows)
    # the window models' look-ahead (declared in seconds: their input is resampled) is counted
    latency = {r["estimator"]: r for r in data["benchmarks"]["learned"]["tables"]["Real-time latency per sample"]}
    for name in ("modela", "modelb", "modelc"):
        assert latency[name]["look-ahead (samples)"] > 0, latency[name]
    # the machine's two-process ceiling: every workload ran alone and paired
    (machine,) = data["benchmarks"]["machine"]["tables"].values()
    assert [r["workload"] for r in machine] == ["python loop", "scalar filter kernel", "SIMD grid kernel"]
    for r in machine:
        assert r["alone (tasks/s)"] > 0 and r["each of two at once (tasks/s)"] > 0
        assert r["ceiling of a 2-way speed-up"] == pytest.approx(2 * r["per-copy speed, two at once / alone"])


def test_descriptions_are_whole_first_paragraphs():
    """docs/performance.md shows each module's first docstring paragraph whole (it once printed the
    first line only: "... against ``ahrs`` (pure")."""
    import importlib
    import pkgutil

    from benchmarks.common import describe

    assert describe("One sentence\nover two lines.\n\nDetails.") == "One sentence over two lines."
    folder = REPO / "benchmarks"
    for m in pkgutil.iter_modules([str(folder)]):
        if m.name.startswith("bench_"):
            text = describe(importlib.import_module(f"benchmarks.{m.name}").__doc__)
            assert text.endswith((".", ")", ":")), f"{m.name}: {text[-40:]!r}"


def test_estimators_page_speed_table_is_the_latest_bench(tmp_path):
    """docs/estimators.md's speed table is the one `make bench` renders from benchmarks/results.json
    (it was hand-copied once and aged by a machine): a bench that changes the numbers and a page
    that was not regenerated fail here. update_block rewrites only the text between its markers."""
    from benchmarks.__main__ import ESTIMATORS_PAGE, SPEED_BLOCK, filters_speed_block, update_block

    results = json.loads((REPO / "benchmarks" / "results.json").read_text())
    body = filters_speed_block(results)
    page = ESTIMATORS_PAGE.read_text()
    assert f"{SPEED_BLOCK[0]}\n{body}\n{SPEED_BLOCK[1]}" in page, "run `make bench` (or python -m benchmarks)"
    by = {r["filter"]: r for r in next(iter(results["benchmarks"]["filters"]["tables"].values()))}
    assert f"| {by['ekf']['imubench M/s']:.1f} / {by['ekf9d']['imubench M/s']:.1f} |" in body
    copy = tmp_path / "page.md"
    copy.write_text(f"before\n{SPEED_BLOCK[0]}\nold\n{SPEED_BLOCK[1]}\nafter\n")
    update_block(copy, SPEED_BLOCK, "new\ntable")
    assert copy.read_text() == f"before\n{SPEED_BLOCK[0]}\nnew\ntable\n{SPEED_BLOCK[1]}\nafter\n"


def test_a_section_kept_from_an_earlier_partial_run_names_its_commit(tmp_path):
    """`--only` keeps the other sections' last results: the page must not date them by the header."""
    from benchmarks.__main__ import write_performance_md
    env = {"imubench": "0.1.0", "git_commit": "new", "packages": {},
           "machine": {"cpu": "cpu", "cores": 2, "python": "3", "platform": "p"}}
    results = {"date": "D2", "environment": env, "benchmarks": {
        "kept": {"title": "Kept", "tables": {}, "measured": {"date": "D1", "git_commit": "old"}},
        "fresh": {"title": "Fresh", "tables": {}, "measured": {"date": "D2", "git_commit": "new"}}}}
    page = tmp_path / "performance.md"
    write_performance_md(results, page)
    text = page.read_text()
    assert "at commit new, D2" in text
    kept, fresh = text.split("## Kept")[1].split("## Fresh")
    assert "Measured at commit old, D1." in kept and "Measured at" not in fresh


def test_timed_runs_carry_no_memory_sampler(tmp_path, monkeypatch):
    """The end-to-end wall times are taken without the psutil sampler (~8% of a CPU: it would slow
    the 2-worker run, whose workers use every CPU, and not the 1-worker run); memory is measured
    in runs of its own."""
    import psutil

    from benchmarks import bench_end_to_end
    from benchmarks.common import user_env

    args = ["-e", "gyro", "-d", "synthetic", "-t", "static_tilted_100hz", "--data-root", "."]
    env = user_env(IMUBENCH_CACHE=str(tmp_path / "cache"))
    made = []

    class Counted(psutil.Process):
        def __init__(self, *a):
            made.append(a)
            super().__init__(*a)

    monkeypatch.setattr(psutil, "Process", Counted)
    timed = bench_end_to_end.timed_run(args + ["--out", str(tmp_path / "a")], env)
    assert made == [] and timed["peak_rss_mib"] is None and timed["wall_s"] > 0
    sampled = bench_end_to_end.timed_run(args + ["--out", str(tmp_path / "b")], env, memory=True)
    assert made and sampled["peak_rss_mib"] > 0
