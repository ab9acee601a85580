"""The warm path (issue 17): digests remembered by the files' stat and recomputed when a file
changes, boxplots copied unless their inputs changed, a warm run that loads neither numba nor
matplotlib and writes the cold run's metrics, the CLI's exit without teardown."""
from __future__ import annotations

import ast
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import imubench
from imubench.core import codehash
from imubench.core.codehash import HashMemo
from imubench.datasets.base import FINGERPRINT_SCHEME, get_dataset
from imubench.report import build_tables, plots

TRIALS = "static_tilted_100hz,combined_100hz"
PACKAGE = Path(codehash.__file__).resolve().parents[1]


@pytest.fixture
def remember_now(monkeypatch):
    """Remember digests of files written just now (the racy window off)."""
    monkeypatch.setattr(codehash, "RACY_NS", -1)


def _counting(path: Path):
    calls = []

    def compute():
        calls.append(1)
        return hashlib.sha256(path.read_bytes()).hexdigest()
    return compute, calls


def test_a_digest_is_reused_across_processes_while_the_file_stats_the_same(tmp_path, remember_now):
    f = tmp_path / "data.bin"
    f.write_bytes(b"a" * 100)
    memo = HashMemo(tmp_path / "hashes.memo")
    compute, calls = _counting(f)
    first = memo.digest("k", [f], compute)
    assert memo.digest("k", [f], compute) == first and len(calls) == 1
    memo.save()
    again = HashMemo(tmp_path / "hashes.memo")  # a new process reads the file
    assert again.digest("k", [f], compute) == first and len(calls) == 1
    assert again.digest("other kind", [f], compute) == first and len(calls) == 2


def test_touch_or_an_edit_recomputes(tmp_path, remember_now):
    f = tmp_path / "data.bin"
    f.write_bytes(b"a" * 100)
    memo = HashMemo(tmp_path / "hashes.memo")
    compute, calls = _counting(f)
    a = memo.digest("k", [f], compute)
    st = f.stat()
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # touch: same bytes, new mtime
    assert memo.digest("k", [f], compute) == a and len(calls) == 2
    f.write_bytes(b"b" * 200)
    assert memo.digest("k", [f], compute) == hashlib.sha256(b"b" * 200).hexdigest() and len(calls) == 3


def test_same_size_and_mtime_but_other_bytes_recomputes_by_ctime(tmp_path, remember_now):
    """The (size, mtime) memo's known hole: the bytes rewritten in place and the mtime set back.
    The ctime (which no program can set back) and the inode are in the key too."""
    f = tmp_path / "data.bin"
    f.write_bytes(b"a" * 100)
    memo = HashMemo(tmp_path / "hashes.memo")
    compute, calls = _counting(f)
    memo.digest("k", [f], compute)
    before = f.stat()
    f.write_bytes(b"b" * 100)
    os.utime(f, ns=(before.st_atime_ns, before.st_mtime_ns))
    after = f.stat()
    assert (after.st_size, after.st_mtime_ns) == (before.st_size, before.st_mtime_ns)
    if after.st_ctime_ns == before.st_ctime_ns:
        pytest.skip("this file system's ctime did not advance between two writes")
    assert memo.digest("k", [f], compute) == hashlib.sha256(b"b" * 100).hexdigest() and len(calls) == 2


def test_a_file_changed_just_before_hashing_is_not_remembered(tmp_path):
    f = tmp_path / "data.bin"
    f.write_bytes(b"a" * 100)  # within RACY_NS: a second write in the same timestamp tick would hide
    memo = HashMemo(tmp_path / "hashes.memo")
    compute, calls = _counting(f)
    memo.digest("k", [f], compute)
    memo.digest("k", [f], compute)
    assert len(calls) == 2
    memo.save()
    assert not (tmp_path / "hashes.memo").exists()


def test_an_edited_or_damaged_memo_is_ignored(tmp_path, remember_now):
    f = tmp_path / "data.bin"
    f.write_bytes(b"a" * 100)
    path = tmp_path / "hashes.memo"
    memo = HashMemo(path)
    compute, calls = _counting(f)
    memo.digest("k", [f], compute)
    memo.save()
    data = json.loads(path.read_text())
    (entry,) = data["entries"].values()
    entry["digest"] = "0" * 64  # edited without its checksum
    path.write_text(json.dumps(data))
    assert HashMemo(path).digest("k", [f], compute) == hashlib.sha256(b"a" * 100).hexdigest()
    path.write_bytes(b"\xff garbage")
    assert HashMemo(path).digest("k", [f], compute) == hashlib.sha256(b"a" * 100).hexdigest()
    assert len(calls) == 3


def test_an_edit_to_the_code_changes_the_remembered_code_hash(tmp_path, remember_now, monkeypatch):
    pkg = tmp_path / "src" / "imubench"
    shutil.copytree(PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pt"))
    monkeypatch.setenv(codehash.HASH_MEMO_ENV, str(tmp_path / "hashes.memo"))
    before = codehash.source_hash(pkg)
    assert codehash.hash_memo().computed == 1 and codehash.source_hash(pkg) == before
    assert codehash.hash_memo().computed == 1  # remembered
    path = pkg / "core" / "fastmetrics.py"
    path.write_text(path.read_text() + "\n# edited\n")
    assert codehash.source_hash(pkg) != before and codehash.hash_memo().computed == 2
    (pkg / "core" / "new_helper.py").write_text("X = 1\n")  # a new file: another file list
    assert codehash.source_hash(pkg) != before and codehash.hash_memo().computed == 3


def test_a_remembered_trial_fingerprint_is_the_hash_of_its_bytes(shared_data, tmp_path, monkeypatch):
    monkeypatch.setenv(codehash.HASH_MEMO_ENV, str(tmp_path / "hashes.memo"))
    adapter = get_dataset("broad", shared_data)
    name = adapter.trials()[0]
    h = hashlib.sha256(f"{FINGERPRINT_SCHEME}|broad".encode())
    for p in adapter.trial_files(name):
        h.update(Path(p).name.encode())
        h.update(Path(p).read_bytes())
    expected = hashlib.sha256(h.hexdigest().encode())
    expected.update(repr(sorted(adapter.options.items())).encode())
    first = adapter.fingerprint(name)
    computed = codehash.hash_memo().computed
    assert first == expected.hexdigest()
    assert adapter.fingerprint(name) == first and codehash.hash_memo().computed == computed


# -- boxplots ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def cold_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("warm")
    df = imubench.run(estimators="gyro,acc,madgwick", datasets="synthetic", trials=TRIALS, executor="serial",
                      cache_dir=tmp / "cache", out=tmp / "cold")
    return tmp, df


def test_palette_is_matplotlibs_tab20():
    import matplotlib.pyplot as plt
    assert plots._TAB20 == tuple(tuple(c) for c in plt.get_cmap("tab20").colors)


def test_boxplots_are_drawn_once_and_again_only_when_their_inputs_change(cold_run, tmp_path, monkeypatch):
    _, df = cold_run
    store = tmp_path / "plots"
    tables = build_tables(df, "inclination")
    (drawn,) = plots.write_boxplots(tables, tmp_path / "a", store=store)
    (kept,) = store.rglob("*.png")
    assert kept.read_bytes() == drawn.read_bytes()

    calls = []
    real = plots.boxplot
    monkeypatch.setattr(plots, "boxplot", lambda *a, **k: calls.append(a) or real(*a, **k))
    (copied,) = plots.write_boxplots(build_tables(df, "inclination"), tmp_path / "b", store=store)
    assert not calls and copied.read_bytes() == drawn.read_bytes()

    changed = df.copy()
    changed.loc[changed.index[0], "inclination"] += 1.0  # one result changed
    plots.write_boxplots(build_tables(changed, "inclination"), tmp_path / "c", store=store)
    assert len(calls) == 1 and len(list(store.rglob("*.png"))) == 2
    plots.write_boxplots(build_tables(df, "inclination"), tmp_path / "d", store=store, by_group=True)
    plots.write_boxplots(build_tables(df, "inclination"), tmp_path / "e", store=store, fmt="svg")
    assert len(calls) == 3
    plots.write_boxplots(build_tables(df, "inclination"), tmp_path / "f")  # no store: always drawn
    assert len(calls) == 4


def test_the_warm_run_writes_the_cold_runs_metrics(cold_run):
    tmp, cold = cold_run
    warm = imubench.run(estimators="gyro,acc,madgwick", datasets="synthetic", trials=TRIALS, executor="serial",
                        cache_dir=tmp / "cache", out=tmp / "warm")
    assert warm["cached"].all() and not cold["cached"].any()
    a = pd.read_csv(tmp / "cold" / "metrics.csv").drop(columns="cached")
    b = pd.read_csv(tmp / "warm" / "metrics.csv").drop(columns="cached")
    pd.testing.assert_frame_equal(a, b, check_exact=True)  # every column but `cached`, every digit


# -- the CLI -----------------------------------------------------------------------------------
def _cli(args, env, check=True):
    return subprocess.run([str(Path(sys.executable).with_name("imubench")), *args], env=env, capture_output=True,
                          text=True, timeout=600, check=check)


def _python(code: str, env=None) -> str:
    """Run ``code`` in a new interpreter (nothing imported yet); its stdout. Fails on a non-zero exit."""
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    return res.stdout


def _loaded_by_cli(args: list[str], modules: tuple[str, ...], env=None) -> list[str]:
    """Which of ``modules`` a new interpreter holds after running ``imubench ARGS`` (exit code 0 required)."""
    probe = ("import sys\nfrom click.testing import CliRunner\nfrom imubench.cli import main\n"
             f"r = CliRunner().invoke(main, {list(args)!r})\nassert r.exit_code == 0, r.output\n"
             f"print(sorted(m for m in {tuple(modules)!r} if m in sys.modules))\n")
    return ast.literal_eval(_python(probe, env).strip().splitlines()[-1])


def test_a_warm_cli_run_loads_neither_numba_nor_matplotlib_and_copies_its_boxplot(tmp_path):
    env = dict(os.environ, IMUBENCH_CACHE=str(tmp_path / "cache"))
    args = ["run", "-e", "madgwick,gyro", "-d", "synthetic", "-t", TRIALS]
    _cli([*args, "--out", str(tmp_path / "cold")], env)
    assert _loaded_by_cli([*args, "--out", str(tmp_path / "warm")], ("numba", "matplotlib"), env) == []
    png = "boxplot_synthetic_inclination.png"
    assert (tmp_path / "warm" / png).read_bytes() == (tmp_path / "cold" / png).read_bytes()


def test_kernels_compile_on_first_use_and_give_numbas_result():
    probe = ("import sys, numpy as np\nimport imubench\nfrom imubench.estimators import get_estimator\n"
             "t = imubench.load_dataset('synthetic')[0]\nest = get_estimator('madgwick')\n"
             "assert 'numba' not in sys.modules\nq = est.estimate(t)\n"
             "from imubench.estimators.classical import madgwick\n"
             "k = madgwick.Madgwick.kernel\nassert 'numba' in sys.modules and k.signatures\n"
             "print(np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-9)\n")
    assert _python(probe).strip() == "True"


def test_the_cli_exits_with_the_runs_code_and_all_its_output(tmp_path):
    env = dict(os.environ, IMUBENCH_CACHE=str(tmp_path / "cache"), COLUMNS="200")
    res = _cli(["run", "-e", "madgwick", "-d", "synthetic", "-t", "static_tilted_100hz", "--timeout", "0.000001",
                "--out", str(tmp_path / "r")], env, check=False)
    assert res.returncode == 3, res.stderr  # a failed job
    assert res.stdout.rstrip().endswith("boxplot: " + str(tmp_path / "r" / "boxplot_synthetic_inclination.png"))
    assert "1 jobs (0 from cache, 1 failed)" in res.stdout
    assert np.isnan(pd.read_csv(tmp_path / "r" / "metrics.csv")["inclination"]).all()


def test_tune_loads_neither_pandas_nor_matplotlib():
    """`imubench tune` prints terminal tables only: the report and runner packages load their
    pandas-backed modules on first use of one of their names, not on import (0.6 s of imports)."""
    args = ["tune", "-e", "madgwick", "-d", "synthetic", "-t", "slow_rotation_100hz", "--grid", "beta=0.02:0.05:2"]
    assert _loaded_by_cli(args, ("pandas", "matplotlib")) == []


def test_lazy_package_names_are_the_functions_even_after_their_module_is_imported():
    probe = ("import imubench.report.formats, imubench.runner.api\nimport imubench.report as R, imubench.runner as U\n"
             "from imubench.report import render, build_tables\nfrom imubench.runner import run\n"
             "assert callable(render) and render is R.render is imubench.report.formats.render\n"
             "assert run is U.run is imubench.runner.api.run and build_tables.__module__ == 'imubench.report.tables'\n"
             "assert sorted(R.__all__) == R.__all__ and all(getattr(R, n) is not None for n in R.__all__)\n")
    _python(probe)


def test_job_as_dict_is_asdict_plus_the_job_id():
    """Job.as_dict (jobs.jsonl) builds its dict field by field: the same dict as dataclasses.asdict,
    for every field a Job, its EstimatorSpec and TrialRef have now or gain later; no shared mutable state."""
    import dataclasses

    from imubench.runner.plan import EstimatorSpec, Job, TrialRef

    job = Job(EstimatorSpec.make("madgwick", {"beta": 0.05, "q0": (1.0, 0.0, 0.0, 0.0)}),
              TrialRef("euroc", "V1_02", "/data", ("rate=100",), (("subtract_bias", True),)),
              timeout_s=30.0, save_estimate=True, extra={"note": {"nested": [1, 2]}})
    d = job.as_dict()
    assert d == {**dataclasses.asdict(job), "job_id": job.job_id}
    assert list(d) == [*(f.name for f in dataclasses.fields(Job)), "job_id"]
    d["extra"]["note"]["nested"].append(3)
    assert job.extra == {"note": {"nested": [1, 2]}}
    assert Job(job.estimator, job.trial).as_dict()["extra"] == {}


def test_a_worker_loads_no_table_or_plot_library(tmp_path):
    """A worker process runs jobs and returns rows: importing pandas (with pyarrow) cost each
    worker ~0.5 s of start-up, paid again by every pool of a cold run."""
    probe = ("import sys\nfrom imubench.runner.execute import run_jobs\nfrom imubench.runner.plan import plan_jobs\n"
             f"jobs = plan_jobs(['madgwick', 'ekf9d', 'vqf-offline'], ['synthetic'], {TRIALS!r})\n"
             f"rows = run_jobs(jobs, {{'cache_dir': {str(tmp_path / 'cache')!r}}})\n"
             "assert [r['status'] for r in rows] == ['ok'] * len(jobs), rows\n"
             "print(sorted(m for m in ('pandas', 'pyarrow', 'matplotlib') if m in sys.modules))\n")
    assert ast.literal_eval(_python(probe).strip().splitlines()[-1]) == []


def test_a_run_with_jobs_to_compute_imports_pandas_and_matplotlib_beside_them():
    """`imubench run` starts planning without pandas, pyarrow or matplotlib (0.5 s + 0.3 s); its
    progress callback imports them in a thread on the first report of a job left to compute (the
    workers start meanwhile), never for a run served from the cache."""
    probe = ("import sys\nfrom imubench.cli.common import preloading\nfrom imubench.cli.run import _preload_report\n"
             "seen = []\nlate = ('pandas', 'pyarrow', 'matplotlib', 'tabulate')\n"
             "assert not [m for m in late if m in sys.modules], [m for m in late if m in sys.modules]\n"
             "cb, started = preloading(lambda *a: seen.append(a), _preload_report)\n"
             "cb(3, 3, 0)\nassert not started and not [m for m in late if m in sys.modules]\n"
             "cb(0, 3, 0)\ncb(1, 3, 0)\nassert len(started) == 1 and seen == [(3, 3, 0), (0, 3, 0), (1, 3, 0)]\n"
             "started[0].join()\n"
             "print(sorted(m for m in ('pandas', 'pyarrow', 'matplotlib.pyplot', 'imubench.report.formats') "
             "if m in sys.modules))\n")
    assert ast.literal_eval(_python(probe).strip().splitlines()[-1]) == [
        "imubench.report.formats", "matplotlib.pyplot", "pandas", "pyarrow"]


def test_a_sweep_plans_without_pandas_scipy_stats_or_plots_and_imports_them_beside_the_jobs():
    """`imubench sweep` imported pandas, scipy.stats (its bootstrap intervals) and, through the
    transforms, scipy.signal at its first step (~3 s on a busy 2-CPU host, before any job); it now
    imports pandas, scipy.stats and pyplot in a thread beside the jobs, and scipy.signal never
    unless a trial is resampled."""
    late = ("pandas", "scipy.stats", "scipy.signal", "matplotlib")
    probe = ("import sys\nimport imubench.cli.sweep as S\n"
             f"late = {late!r}\n"
             "print(sorted(m for m in late if m in sys.modules))\n"
             "S._preload_summary()\n"
             "print(sorted(m for m in late if m in sys.modules))\n")
    before, after = (ast.literal_eval(line) for line in _python(probe).strip().splitlines()[-2:])
    assert before == [] and after == ["matplotlib", "pandas", "scipy.stats"]


def test_only_resampling_imports_scipy_signal():
    """A sweep's workers apply its transforms: scipy.signal (~1 s to import) only for `rate`."""
    probe = ("import sys\nimport imubench\nfrom imubench.transforms import apply_transforms\n"
             f"t = imubench.load_dataset('synthetic', trials={TRIALS!r})[0]\n"
             "for spec in ('copy=1', 'gyro_noise=0.01', 'gyro_bias=0.01', 'drop=0.1'):\n"
             "    apply_transforms(t, [spec])\n"
             "print('scipy.signal' in sys.modules)\n"
             "r = apply_transforms(t, ['rate=50'])\n"
             "print('scipy.signal' in sys.modules, round(r.fs))\n")
    out = _python(probe).strip().splitlines()
    assert out[-2:] == ["False", "True 50"]
