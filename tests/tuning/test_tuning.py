"""Tuning: grid syntax, compiled metrics = core metrics, the four strategies, parameter files, CLI."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.core.fastmetrics import FAST_METRICS, grid_metrics
from imubench.core.metrics import evaluate
from imubench.core.names import UnknownNameError
from imubench.datasets.synthetic import SEED, SPECS, generate_trial
from imubench.estimators import get_estimator
from imubench.runner.api import load_params_file
from imubench.tuning import (
    STRATEGIES,
    TuneResult,
    expand,
    grid_search,
    load_params,
    parse_axis,
    parse_grid,
    save_params,
)


def synthetic(name: str, n: int | None = None):
    i = next(i for i, s in enumerate(SPECS) if s.name == name)
    t = generate_trial(SPECS[i], SEED + i)
    if n:
        t = t.replace(**{k: getattr(t, k)[:n] for k in ("t", "gyr", "acc", "mag", "quat_ref", "eval_mask")})
    return t


@pytest.fixture(scope="module")
def trials():
    return [synthetic("slow_rotation_100hz", 2500), synthetic("combined_100hz", 2500),
            synthetic("fast_rotation_200hz", 3000)]


# -- grid ------------------------------------------------------------------------------------
def test_range_is_inclusive_and_clean():
    name, vals = parse_axis("beta=0.01:0.30:30")
    assert name == "beta" and len(vals) == 30
    assert vals[0] == 0.01 and vals[11] == 0.12 and vals[-1] == 0.3  # BROAD's grid, exact decimals
    assert vals == [round(0.01 * k, 2) for k in range(1, 31)]


def test_log_list_and_scalar_values():
    assert parse_axis("tau=0.1:10:3:log")[1] == [0.1, 1.0, 10.0]
    assert parse_axis("kp=0.5,1,2")[1] == [0.5, 1, 2]
    assert parse_axis("legacy_c=true,false")[1] == [True, False]
    assert parse_axis("tau_mag=none,2")[1] == [None, 2]


@pytest.mark.parametrize("bad", ["beta", "beta=", "beta=1:2", "beta=1:2:x", "beta=1:2:0", "beta=0:1:3:log",
                                 "beta=1:2:3:lin"])
def test_bad_axes_are_refused(bad):
    with pytest.raises(ValueError):
        parse_axis(bad)


def test_product_order_and_duplicates():
    axes = parse_grid(["kp=1,2", "ki=0,0.1,0.2"])
    assert expand(axes)[:4] == [{"kp": 1, "ki": 0}, {"kp": 1, "ki": 0.1}, {"kp": 1, "ki": 0.2}, {"kp": 2, "ki": 0}]
    with pytest.raises(ValueError, match="twice"):
        parse_grid(["kp=1", "kp=2"])


# -- compiled metrics ------------------------------------------------------------------------
def test_compiled_metrics_equal_core_metrics():
    tr = synthetic("mag_disturbance_100hz")
    q_ref = tr.quat_ref.copy()
    q_ref[100:180] = np.nan            # reference gaps, as in BROAD
    mask = tr.eval_mask.copy()
    mask[3000:3500] = False
    tr = tr.replace(quat_ref=q_ref, eval_mask=mask)
    ests = np.stack([get_estimator(n).estimate(tr) for n in ("madgwick", "mahony9d", "cf")])
    ests[1, 4000:4100] *= -1.0          # the sign of a quaternion must not matter
    fast = grid_metrics(ests, tr.quat_ref, tr.eval_mask)
    for p in range(len(ests)):
        ref = evaluate(tr, ests[p])
        for j, m in enumerate(FAST_METRICS):
            assert fast[p, j] == pytest.approx(ref[m], abs=1e-9), m


def test_compiled_metrics_refuse_non_finite_estimates():
    tr = synthetic("static_tilted_100hz", 800)  # evaluated from 5 s on
    q = get_estimator("madgwick").estimate(tr)
    bad = q.copy()
    bad[7] = np.nan
    out = grid_metrics(np.stack([q, bad]), tr.quat_ref, tr.eval_mask, ("total", "inclination"))
    assert np.all(np.isfinite(out[0, [0, 2]])) and np.all(np.isnan(out[0, [1, 3, 4]]))
    assert np.all(np.isnan(out[1]))


# -- strategies ------------------------------------------------------------------------------
def _result(errors: np.ndarray) -> TuneResult:
    p, t = errors.shape
    return TuneResult(estimator="x", fixed={}, axes={"g": list(range(p))}, settings=[{"g": i} for i in range(p)],
                      trials=[f"t{j}" for j in range(t)], metric="inclination", metrics=("inclination",),
                      errors=errors[:, :, None], default_params={"g": -1}, default_errors=np.full((t, 1), 9.0))


#: rows: settings, columns: trials
KNOWN_TABLE = np.array([[1.0, 5.0, 5.0],
                        [3.0, 3.0, 3.0],
                        [5.0, 1.0, 2.0],
                        [9.0, 9.0, 0.5]])


def test_strategies_on_a_known_table():
    r = _result(KNOWN_TABLE)
    assert r.choice("tagp") == [2, 2, 2]                # means 3.67, 3.0, 2.67, 6.17
    assert r.choice("per_trial") == [0, 2, 3]
    assert r.choice("loto")[0] == 2                      # without t0: means 5, 3, 1.5, 4.75
    rows = r.table("per_trial")
    assert [row["inclination"] for row in rows[:-1]] == [1.0, 1.0, 0.5]
    assert rows[-1]["trial"] == "mean" and rows[-1]["inclination"] == pytest.approx(2.5 / 3)
    assert [row["inclination"] for row in r.table("default")[:-1]] == [9.0, 9.0, 9.0]
    assert r.best_params() == {"g": 2}


def test_loto_ties_go_to_the_first_setting():
    r = _result(KNOWN_TABLE)
    # without t1: (t0, t2) means 3.0, 3.0, 3.5, 4.75 -> setting 0; without t2: 3.0, 3.0, 3.0, 9.0 -> setting 0
    assert r.choice("loto")[1:] == [0, 0]
    assert r.table("loto")[1]["inclination"] == 5.0


def test_nan_settings_are_never_chosen():
    e = np.array([[np.nan, 0.1], [2.0, 2.0], [1.0, 3.0]])
    r = _result(e)
    assert r.choice("tagp") == [1, 1] and r.choice("per_trial") == [2, 0]


def test_grid_search_equals_single_estimates(trials):
    res = grid_search("mahony", trials, parse_grid(["kp=0.3,1.5", "ki=0,0.01"]))
    assert res.metric == "inclination" and res.metrics == ("inclination", "total_aligned")
    for i, s in enumerate(res.settings):
        for j, tr in enumerate(trials):
            m = evaluate(tr, get_estimator("mahony", **s).estimate(tr))
            assert res.errors[i, j, 0] == pytest.approx(m["inclination"], abs=1e-9)
            assert res.errors[i, j, 1] == pytest.approx(m["total_aligned"], abs=1e-9)
    d = evaluate(trials[0], get_estimator("mahony").estimate(trials[0]))
    assert res.default_errors[0, 0] == pytest.approx(d["inclination"], abs=1e-9)
    for s in STRATEGIES:
        assert len(res.table(s)) == len(trials) + 1
    json.dumps(res.to_dict())


@pytest.mark.parametrize("name", ["madgwick", "mahony", "ekf"])
def test_trials_on_threads_give_the_same_bits_and_report_every_trial(trials, monkeypatch, name):
    """A compiled filter's grid search runs whole trials on the grid threads (its kernels release
    the GIL); the errors are those of one thread, bit for bit, and progress counts every trial."""
    from imubench.core import parallel
    axis = {"madgwick": "beta=0.02,0.1,0.3", "mahony": "kp=0.3,1.5,3", "ekf": "gyr_noise=0.001,0.01"}[name]
    assert get_estimator(name).grid_threads_safe
    runs, calls = {}, {}
    for threads in ("1", "2", "3"):
        monkeypatch.setenv(parallel.THREADS_ENV, threads)
        seen = []
        runs[threads] = grid_search(name, trials * 2, parse_grid([axis]),
                                    progress=lambda i, n, key, seen=seen: seen.append((i, n, key)))
        calls[threads] = seen
    for threads in ("2", "3"):
        assert np.array_equal(runs[threads].errors, runs["1"].errors)
        assert np.array_equal(runs[threads].default_errors, runs["1"].default_errors)
        assert [c[0] for c in calls[threads]] == list(range(1, 7)) and {c[1] for c in calls[threads]} == {6}
        assert sorted(c[2] for c in calls[threads]) == sorted(t.key for t in trials * 2)


def test_other_estimators_run_their_grids_in_the_calling_thread(trials, monkeypatch):
    import threading

    from imubench.core import parallel
    from imubench.estimators.base import Estimator
    monkeypatch.setenv(parallel.THREADS_ENV, "2")
    where = []
    real = Estimator.estimate_grid

    def spy(self, trs, settings):
        where.append(threading.current_thread() is threading.main_thread())
        return real(self, trs, settings)
    monkeypatch.setattr(Estimator, "estimate_grid", spy)
    assert not get_estimator("vqf").grid_threads_safe
    grid_search("vqf", trials[:2], {"tau_acc": [2.0, 3.0]})
    assert where == [True, True]
    where.clear()
    grid_search("madgwick", trials[:2], {"beta": [0.05, 0.1]})
    assert where == [False, False]


def test_a_failing_trial_on_a_thread_is_raised(trials, monkeypatch):
    from imubench.core import parallel
    from imubench.estimators.base import Estimator
    monkeypatch.setenv(parallel.THREADS_ENV, "2")
    real = Estimator.estimate_grid

    def fail_on(self, trs, settings):
        if trs[0] is trials[1]:
            raise RuntimeError(f"kernel failed on {trs[0].key}")
        return real(self, trs, settings)
    monkeypatch.setattr(Estimator, "estimate_grid", fail_on)
    with pytest.raises(RuntimeError, match=f"kernel failed on {trials[1].key}"):
        grid_search("madgwick", trials, {"beta": [0.05, 0.1]})


def test_grid_search_validates(trials):
    with pytest.raises(ValueError, match="no parameter"):
        grid_search("madgwick", trials, {"gain": [1.0]})
    with pytest.raises(ValueError, match="needs a heading"):
        grid_search("madgwick", trials, {"beta": [0.1]}, metric="total")
    with pytest.raises(ValueError, match="both fixed"):
        grid_search("madgwick9d", trials, {"beta": [0.1]}, fixed={"beta": 0.2})
    res = grid_search("madgwick9d", trials, {"beta": [0.05, 0.2]}, fixed={"legacy_c": True})
    assert res.metric == "total" and res.best_params()["legacy_c"] is True


# -- parameter files -------------------------------------------------------------------------
def test_params_file_roundtrip_and_merge(tmp_path):
    f = tmp_path / "p.json"
    save_params(f, {"madgwick": {"beta": 0.03}}, {"madgwick": {"strategy": "tagp"}})
    save_params(f, {"Mahony9D": {"kp": 0.74, "ki": 0.0012}})
    assert load_params(f) == {"madgwick": {"beta": 0.03}, "mahony9d": {"kp": 0.74, "ki": 0.0012}}
    doc = json.loads(f.read_text())
    assert doc["format"] == "imubench-params/1" and doc["provenance"] == {"madgwick": {"strategy": "tagp"}}
    assert load_params_file(f) == load_params(f)  # the runner's reader understands the file
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps({"cf": {"tau": 2.0}}))
    assert load_params(bare) == {"cf": {"tau": 2.0}}


def test_params_file_errors(tmp_path):
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"madgwik": {"beta": 0.1}}))
    with pytest.raises(UnknownNameError, match="madgwick"):
        load_params(f)
    f.write_text(json.dumps({"madgwick": {"gain": 0.1}}))
    with pytest.raises(ValueError, match="no parameter"):
        load_params(f)
    f.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_params(f)
    f.write_text(json.dumps({"format": "imubench-params/9", "params": {}}))
    with pytest.raises(ValueError, match="unsupported format"):
        load_params(f)


# -- CLI -------------------------------------------------------------------------------------
def test_tune_cli_prints_four_tables_and_saves(tmp_path):
    f = tmp_path / "tuned.json"
    res = CliRunner().invoke(main, ["tune", "-e", "cf", "-d", "synthetic", "-t", "slow_rotation_50hz,combined_100hz",
                                    "--grid", "tau=0.3:3:4", "--save", str(f), "--results", str(tmp_path / "r.json")])
    assert res.exit_code == 0, res.output
    for title in ("(a) default", "(b) best common", "(c) per-trial", "(d) leave-one-trial-out"):
        assert title in res.output
    saved = load_params(f)
    # saved under labels (issue 15): `run --params FILE -e cf,cf@tagp` shows default and tuned side by side
    assert set(saved) == {"cf@tagp", "cf@tagp-synthetic"} and saved["cf@tagp"]["tau"] in (0.3, 1.2, 2.1, 3.0)
    assert saved["cf@tagp-synthetic"] == saved["cf@tagp"]
    full = json.loads((tmp_path / "r.json").read_text())
    assert len(full["settings"]) == 4 and len(full["trials"]) == 2


def test_tune_cli_user_errors():
    r = CliRunner().invoke(main, ["tune", "-e", "madgwick", "-d", "synthetic", "--grid", "beta=1:2"])
    assert r.exit_code == 2 and "START:STOP:COUNT" in r.output
    r = CliRunner().invoke(main, ["tune", "-e", "madgwik", "-d", "synthetic", "--grid", "beta=0.1,0.2"])
    assert r.exit_code == 2 and "madgwick" in r.output
    r = CliRunner().invoke(main, ["tune", "-e", "madgwick", "-d", "synthetic", "--grid", "beta=0.1", "--set",
                                  "mahony.kp=1"])
    assert r.exit_code == 2


def test_the_tune_command_keeps_freed_grid_blocks(monkeypatch):
    """`imubench tune` raises glibc's mmap/trim thresholds (each trial's (N, 4, P) block is then
    reused instead of faulted in again); the results are the same either way."""
    import imubench.training.memory as memory
    calls = []
    monkeypatch.setattr(memory, "tune_malloc", lambda *a, **k: calls.append(a) or True)
    args = ["tune", "-e", "madgwick", "-d", "synthetic", "-t", "combined_100hz", "--grid", "beta=0.05,0.1", "-q"]
    with_tuning = CliRunner().invoke(main, args)
    assert with_tuning.exit_code == 0, with_tuning.output
    assert calls == [()]
    monkeypatch.setattr(memory, "tune_malloc", lambda *a, **k: False)
    without = CliRunner().invoke(main, args)
    strip = lambda out: [ln for ln in out.splitlines() if " s" not in ln]  # noqa: E731  (elapsed time)
    assert strip(with_tuning.output) == strip(without.output)


def test_tune_from_the_command_line_ends_without_teardown_and_writes_everything(tmp_path):
    """`imubench tune` stops its grid threads and ends with os._exit once every file is written
    (the interpreter's teardown of numba, numpy and torch cost 0.2-0.4 s): a plugin's object whose
    finaliser would run at teardown never runs, the saved files are complete, exit code 0."""
    import subprocess
    import sys

    plugin = tmp_path / "probe_plugin.py"
    plugin.write_text("class _Probe:\n    def __del__(self, _open=open):  # builtins may be gone at teardown\n"
                      f"        _open({str(tmp_path / 'teardown')!r}, 'w').write('ran')\n_PROBE = _Probe()\n")
    env = dict(os.environ, IMUBENCH_THREADS="2")
    res = subprocess.run([str(Path(sys.executable).with_name("imubench")), "tune", "--plugin", str(plugin), "-e",
                          "madgwick", "-d", "synthetic", "-t", "slow_rotation_50hz", "--grid", "beta=0.01:0.3:9",
                          "--save", str(tmp_path / "p.json"), "--results", str(tmp_path / "r.json")],
                         capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "wrote the full grid to" in res.stdout
    assert len(json.loads((tmp_path / "r.json").read_text())["settings"]) == 9
    assert set(load_params(tmp_path / "p.json")) == {"madgwick@tagp", "madgwick@tagp-synthetic"}
    assert not (tmp_path / "teardown").exists()


def test_close_pools_stops_the_grid_threads():
    import threading

    from imubench.core import parallel
    from imubench.core.parallel import close_pools, run_chunks

    seen = []
    run_chunks(lambda lo, hi: seen.append((lo, hi)), 16, 4, threads=2)
    assert sorted(seen) == [(0, 8), (8, 16)]
    parallel.map_threads(lambda x: x, [1, 2], 2)
    assert any(t.name.startswith("imubench-grid") for t in threading.enumerate())
    assert any(t.name.startswith("imubench-task") for t in threading.enumerate())
    close_pools()
    assert not any(t.name.startswith(("imubench-grid", "imubench-task")) for t in threading.enumerate())
    run_chunks(lambda lo, hi: seen.append((lo, hi)), 16, 4, threads=2)  # a new pool when needed again
    assert len(seen) == 4
    close_pools()
