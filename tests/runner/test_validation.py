"""Every parameter value is checked against its declaration before any job runs (exit 2, one
message listing every bad value); list values work; a bad --metric fails before the run."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.core.errors import UsageError
from imubench.estimators import checks
from imubench.estimators.base import Estimator, EstimatorTags, Param, estimator_class, list_estimators
from imubench.runner.plan import plan_jobs

TRIAL = "static_tilted_100hz"


def _run(args, tmp_path):
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["run", "-d", "synthetic", "-t", TRIAL, "--executor", "serial", "-q",
                                    "--no-cache", "--out", str(out), *args])
    return res, out


@pytest.mark.parametrize("value, expected", [
    ("abc", "madgwick.beta: expected float >= 0, got 'abc'"),
    ("-1", "madgwick.beta: expected float >= 0, got -1"),
    ("true", "madgwick.beta: expected float >= 0, got True"),
    ("[1,2]", "madgwick.beta: expected float >= 0, got [1, 2]"),
])
def test_bad_value_exits_2_before_any_job(tmp_path, value, expected):
    res, out = _run(["-e", "madgwick", "--set", f"madgwick.beta={value}"], tmp_path)
    assert res.exit_code == 2, res.output
    assert expected in res.output
    assert not out.exists()  # nothing ran, no run directory


def test_every_bad_value_in_one_message(tmp_path):
    res, out = _run(["-e", "madgwick,vqf,ekf", "--set", "madgwick.beta=abc", "--set", "vqf.tau_acc=0",
                     "--set", "ekf.backend=cuda", "--set", "ekf.q0=[0,0,0,0]"], tmp_path)
    assert res.exit_code == 2, res.output
    text = " ".join(res.output.split())
    assert "4 bad parameter values" in text
    for part in ("madgwick.beta: expected float >= 0", "vqf.tau_acc: expected float > 0, got 0",
                 "ekf.backend: expected one of 'numba', 'filterpy', got 'cuda'",
                 "ekf.q0: expected 4 numbers w,x,y,z or 'broad' or None, got [0, 0, 0, 0]"):
        assert part in text
    assert not out.exists()


def test_bad_value_in_params_file(tmp_path):
    pfile = tmp_path / "p.json"
    pfile.write_text(json.dumps({"mahony": {"kp": "fast", "ki": -0.1}}))
    res, out = _run(["-e", "mahony", "--params", str(pfile)], tmp_path)
    assert res.exit_code == 2, res.output
    assert "mahony.kp: expected float >= 0, got 'fast'" in res.output
    assert "mahony.ki: expected float >= 0, got -0.1" in res.output


def test_list_values_from_set_and_params_file(tmp_path):
    res, out = _run(["-e", "ekf", "--set", "ekf.q0=[1,0,0,0]"], tmp_path)
    assert res.exit_code == 0, res.output
    pfile = tmp_path / "p.json"
    pfile.write_text(json.dumps({"madgwick": {"q0": [1, 0, 0, 0]}}))
    res2 = CliRunner().invoke(main, ["run", "-e", "madgwick", "-d", "synthetic", "-t", TRIAL, "--executor",
                                     "serial", "-q", "--no-cache", "--out", str(tmp_path / "r2"), "--params",
                                     str(pfile)])
    assert res2.exit_code == 0, res2.output
    jobs = plan_jobs(["madgwick"], ["synthetic"], TRIAL, params={"madgwick": {"q0": [1, 0, 0, 0], "beta": 1}})
    assert jobs[0].estimator.param_dict == {"q0": (1.0, 0.0, 0.0, 0.0), "beta": 1.0}
    assert hash(jobs[0])  # hashable again


def test_bad_metric_fails_before_the_run(tmp_path):
    res, out = _run(["-e", "madgwick", "--metric", "foo"], tmp_path)
    assert res.exit_code == 2, res.output
    assert "foo" in res.output and "inclination" in res.output
    assert not out.exists()


def test_plan_jobs_raises_usage_error():
    with pytest.raises(UsageError, match=r"a bad parameter value: cf\.tau: expected float >= 0, got -2"):
        plan_jobs(["cf"], ["synthetic"], TRIAL, params={"cf": {"tau": -2}})


def test_param_coerce():
    f = Param("float", 0.0, 1.0)
    assert f.coerce(1) == 1.0 and isinstance(f.coerce(1), float)
    for bad in (1.5, -0.1, True, "0.5", float("nan"), None, [0.5]):
        with pytest.raises(ValueError):
            f.coerce(bad)
    assert Param("float", 0.0, low_open=True).describe() == "float > 0"
    assert Param("int", 1).coerce(3.0) == 3
    with pytest.raises(ValueError):
        Param("int", 1).coerce(2.5)
    b = Param("bool")
    assert b.coerce("off") is False and b.coerce(1) is True and b.coerce(True) is True
    with pytest.raises(ValueError):
        b.coerce(0.5)
    assert Param("quat", none_ok=True).coerce(None) is None
    with pytest.raises(ValueError):
        Param("quat").coerce("1,0,0,0")


def test_every_registered_estimator_declares_its_parameters():
    for name in list_estimators():
        cls = estimator_class(name)
        defaults = cls.param_defaults()
        assert set(cls.param_spec) == set(defaults), name
        values, problems = cls.check_param_values(defaults)
        assert not problems, (name, problems)


def test_conformance_check_wants_declarations():
    class Undeclared(Estimator):
        name = "undeclared"
        tags = EstimatorTags()
        param_help = {"gain": "a gain"}
        tuning = "none"

        def __init__(self, gain: float = -1.0):
            self.gain = gain

    with pytest.raises(AssertionError, match="param_spec does not declare"):
        checks.check_params(Undeclared())
    Undeclared.param_spec = {"gain": Param("float", 0.0)}
    with pytest.raises(AssertionError, match="defaults outside their declared range"):
        checks.check_params(Undeclared())


def test_vqf_bad_tau_acc_is_an_error_not_an_abort():
    """VQF's C++ asserts tau > 0 (SIGABRT); the declared range stops the value before native code."""
    code = ("import imubench\n"
            "tr = imubench.load_dataset('synthetic')[0]\n"
            "try:\n"
            "    imubench.get_estimator('vqf', tau_acc=0.0).estimate(tr)\n"
            "except ValueError as exc:\n"
            "    print('refused:', exc)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "refused: estimator 'vqf': tau_acc: expected float > 0, got 0.0" in res.stdout


def test_help_shows_the_declared_ranges():
    from pathlib import Path

    cli = Path(sys.executable).with_name("imubench")
    res = subprocess.run([str(cli), "estimators", "-v"], capture_output=True, text=True, timeout=300,
                         env={**__import__("os").environ, "COLUMNS": "300"})
    assert res.returncode == 0, res.stderr
    assert "beta=0.1 (float >= 0): gradient-descent gain" in res.stdout
    assert "tau_acc=3.0 (float > 0)" in res.stdout


def test_tune_grid_checked_against_the_declarations():
    import imubench
    from imubench.tuning.search import grid_search

    trials = imubench.load_dataset("synthetic")[:1]
    with pytest.raises(UsageError, match=r"estimator 'madgwick': beta: expected float >= 0, got -1"):
        grid_search("madgwick", trials, {"beta": [-1, 0.1]})


def test_quaternion_parameter_takes_its_named_states():
    from imubench.estimators import Param
    spec = Param("quat", none_ok=True, choices=("broad",))
    assert spec.coerce("broad") == "broad" and spec.coerce(" BROAD ") == "broad"
    assert spec.coerce([1, 0, 0, 0]) == (1.0, 0.0, 0.0, 0.0) and spec.coerce(None) is None
    with pytest.raises(ValueError, match="4 numbers w,x,y,z or 'broad'"):
        spec.coerce("north")
