"""Routes in for the user's own estimator (plugins, entry points, instances, --check) and
comparisons (labelled variants, tuned files, report selection, BROAD's start)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.estimators import Estimator, EstimatorTags
from imubench.estimators.base import REGISTRY
from imubench.estimators.floors import tilt_from_acc

CLI = str(Path(sys.executable).with_name("imubench"))
TRIAL = "static_tilted_100hz"

PLUGIN = textwrap.dedent('''
    import numpy as np
    from imubench.estimators import Estimator, EstimatorTags, register_estimator
    from imubench.estimators.floors import tilt_from_acc

    @register_estimator("{name}")
    class Tilt(Estimator):
        """Accelerometer tilt (a test plugin)."""
        tags = EstimatorTags()
        param_help = {{"gain": "unused, 1"}}
        tuning = "none"
        def __init__(self, gain: float = 1.0):
            self.gain = gain
        def _estimate(self, s):
            return tilt_from_acc(s.acc)
''')


def _env(**extra):
    return dict(os.environ, COLUMNS="250", PYTHONPATH=os.pathsep.join(sys.path), **extra)


def _cli(*args, env=None, cwd=None):
    return subprocess.run([CLI, *args], capture_output=True, text=True, env=env or _env(), cwd=cwd, timeout=600)


def test_plugin_file_runs_in_workers_and_resumes_without_the_option(tmp_path):
    plugin = tmp_path / "tiltplugin.py"
    plugin.write_text(PLUGIN.format(name="t-tiltplugin"))
    out = tmp_path / "run"
    res = _cli("run", "--plugin", str(plugin), "-e", "t-tiltplugin,gyro", "-d", "synthetic", "-t", TRIAL,
               "--out", str(out), "--executor", "process", "-j", "1", "-q")
    assert res.returncode == 0, res.stderr
    df = pd.read_csv(out / "metrics.csv")
    assert (df["status"] == "ok").all() and set(df["estimator"]) == {"t-tiltplugin", "gyro"}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["plugins"] == [str(plugin.resolve())]
    # an interrupted run: resume it without --plugin, in a fresh process
    manifest["status"] = "interrupted"
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "metrics.csv").unlink()
    res = _cli("run", "--resume", str(out), "-q", "--executor", "serial")
    assert res.returncode == 0, res.stderr
    assert set(pd.read_csv(out / "metrics.csv")["estimator"]) == {"t-tiltplugin", "gyro"}


def test_env_plugins_and_a_broken_plugin(tmp_path):
    plugin = tmp_path / "envplugin.py"
    plugin.write_text(PLUGIN.format(name="t-envplugin"))
    res = _cli("estimators", env=_env(IMUBENCH_PLUGINS=os.pathsep.join([str(plugin), "json"])))
    assert res.returncode == 0 and "t-envplugin" in res.stdout, res.stderr
    broken = tmp_path / "broken.py"
    broken.write_text("import numpy\nraise RuntimeError('no licence server')\n")
    for args in (["run", "--plugin", str(broken), "-e", "gyro", "-d", "synthetic"],
                 ["estimators", "--plugin", str(broken)], ["report", "--plugin", "no_such_module_xyz"]):
        res = _cli(*args)
        assert res.returncode == 2, (args, res.stderr)
        assert "error: plugin" in res.stderr and "Traceback" not in res.stderr
    assert str(broken) in res.stderr or "no_such_module_xyz" in res.stderr
    res = _cli("estimators", "--plugin", str(broken))
    assert "RuntimeError: no licence server" in res.stderr and "broken.py:2" in res.stderr


def test_entry_point_recipe_and_conflicts(tmp_path, make_plugin):
    """The documented recipe: a decorated class and an entry point naming it. Then a second
    distribution with another class under the same name: a conflict naming both."""
    env = make_plugin("t_recipe", PLUGIN.format(name="t-recipe"),
                      {"imubench.estimators": {"t-recipe": "t_recipe:Tilt"}})
    code = (f"import imubench; df = imubench.run('t-recipe', 'synthetic', trials={TRIAL!r}, executor='serial', "
            f"out={str(tmp_path / 'out')!r}); print(df['status'].tolist())")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "['ok']"
    res = _cli("estimators", "-v", env=env)
    assert res.returncode == 0 and "t-recipe" in res.stdout and "conflict" not in res.stdout
    assert "distribution t-recipe 0.1" in res.stdout
    env = make_plugin("t_rival", PLUGIN.format(name="t-recipe").replace("class Tilt", "class Rival"),
                      {"imubench.estimators": {"t-recipe": "t_rival:Rival"}})
    res = _cli("estimators", env=env)
    assert res.returncode == 0 and "conflict" in res.stdout
    for text in ("t_recipe:Tilt", "t_rival:Rival", "distribution t-rival 0.1", "distribution t-recipe 0.1"):
        assert text in res.stdout.replace("\n", " ").replace("│", " ") or text in res.stdout, text
    res = _cli("run", "-e", "t-recipe", "-d", "synthetic", "-t", TRIAL, "--out", str(tmp_path / "r2"), env=env)
    assert res.returncode == 2 and "t_recipe:Tilt" in res.stderr and "t_rival:Rival" in res.stderr


def test_same_class_twice_is_one_entry_and_two_classes_conflict():
    from imubench.core.registry import RegistryConflict

    class A(Estimator):
        def __init__(self):
            pass

    class B(A):
        pass

    try:
        REGISTRY.register("t-twice")(A)
        REGISTRY.register("t-twice")(A)
        REGISTRY.register("t-twice", f"{A.__module__}:{A.__qualname__}")
        assert REGISTRY.get("t-twice") is A
        REGISTRY.register("t-twice")(B)
        with pytest.raises(RegistryConflict, match=r"t-twice.*2 different classes.*\.A from module .*\.B from module"):
            REGISTRY.get("t-twice")
        assert "t-twice" in REGISTRY.names()
    finally:
        REGISTRY.unregister("t-twice")


class InstanceFilter(Estimator):
    """Accelerometer tilt, for the instance route of ``imubench.run``."""
    tags = EstimatorTags()
    param_help = {"gain": "unused"}

    def __init__(self, gain: float = 0.1):
        self.gain = gain

    def _estimate(self, s):
        return tilt_from_acc(s.acc)


def test_run_takes_estimator_instances(tmp_path):
    import imubench
    try:
        df = imubench.run(estimators=[InstanceFilter(gain=0.2), "madgwick", InstanceFilter()], datasets="synthetic",
                          trials=TRIAL, executor="process", jobs=1, out=tmp_path / "r")
    finally:
        REGISTRY.unregister("instancefilter")
    assert df["estimator"].tolist() == ["instancefilter(gain=0.2)", "madgwick", "instancefilter@2"]
    assert (df["status"] == "ok").all()
    assert json.loads(df["params"].iloc[0]) == {"gain": 0.2}


def test_labelled_variants_set_and_params_by_label(tmp_path):
    pfile = tmp_path / "p.json"
    pfile.write_text(json.dumps({"madgwick@file": {"beta": 0.2}, "mahony": {"kp": 1.0},
                                 "madgwick@tuned": {"beta": 0.5}}))
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["run", "-e", "madgwick,madgwick@tuned,madgwick@file", "-d", "synthetic",
                                    "-t", TRIAL, "--set", "madgwick@tuned.beta=0.03", "--params", str(pfile),
                                    "--out", str(out), "--executor", "serial"])
    assert res.exit_code == 0, res.output
    assert "note: --set madgwick@tuned.beta=0.03 overrides 0.5 from --params" in res.output
    df = pd.read_csv(out / "metrics.csv")
    beta = {r.estimator: json.loads(r.params)["beta"] for r in df.itertuples()}
    assert beta == {"madgwick": 0.1, "madgwick@tuned": 0.03, "madgwick@file": 0.2}
    assert "madgwick@tuned" in res.output and len(set(df["job_id"])) == 3
    res = CliRunner().invoke(main, ["run", "-e", "madgwick", "-d", "synthetic", "-t", TRIAL, "--set",
                                    "madgwick@nope.beta=1", "--executor", "serial", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "madgwick@nope" in res.output


def test_tune_save_writes_tagp_labels_that_run_shows_side_by_side(tmp_path):
    saved = tmp_path / "tuned.json"
    res = CliRunner().invoke(main, ["tune", "--estimator", "madgwick", "-d", "synthetic", "-t", "static_*",
                                    "--grid", "beta=0.02,0.2", "--save", str(saved), "-q"])
    assert res.exit_code == 0, res.output
    doc = json.loads(saved.read_text())
    assert set(doc["params"]) == {"madgwick@tagp", "madgwick@tagp-synthetic"}
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["run", "--params", str(saved), "-e", "madgwick,madgwick@tagp", "-d", "synthetic",
                                    "-t", TRIAL, "--out", str(out), "--executor", "serial"])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out / "metrics.csv")
    assert df["estimator"].tolist() == ["madgwick", "madgwick@tagp"]
    assert json.loads(df["params"].iloc[1])["beta"] == doc["params"]["madgwick@tagp"]["beta"]


def test_a_checkpoint_parameter_labels_by_file_name():
    from imubench.runner.plan import params_label
    assert params_label("modela", {"weights": "runs/x/mine.pt", "stride": 2}, {"weights": "shipped", "stride": 2}) \
        == "modela@mine"
    assert params_label("modelb", {"weights": "results/train/modelb/best.pt"}, {"weights": "shipped"}) \
        == "modelb@modelb-best"


def test_report_selects_estimators_trials_datasets(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out, extra in ((a, []), (b, ["--set", "madgwick.beta=0.05"])):
        res = CliRunner().invoke(main, ["run", "-e", "madgwick,gyro,acc", "-d", "synthetic", "-t",
                                        f"{TRIAL},slow_rotation_100hz", "--out", str(out), "--executor", "serial",
                                        "-q", *extra])
        assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["report", str(a), "-e", "gyro,acc", "-t", "slow_*", "-d", "synthetic",
                                    "--format", "csv", "--no-plots"])
    assert res.exit_code == 0, res.output
    assert res.output.splitlines()[0] == "trial,dataset,gyro,acc" and TRIAL not in res.output
    res = CliRunner().invoke(main, ["report", str(a), "-e", "nosuch", "--no-plots"])
    assert res.exit_code == 2 and "it has: madgwick, gyro, acc" in res.output
    res = CliRunner().invoke(main, ["report", "--compare", str(a), str(b), "-e", "gyro", "-t", "slow_*",
                                    "--format", "csv"])
    assert res.exit_code == 0, res.output
    assert "madgwick" not in res.output and "gyro" in res.output and TRIAL not in res.output


def test_estimators_check_table_and_exit_code(tmp_path):
    res = CliRunner().invoke(main, ["estimators", "--check", "acc"])
    assert res.exit_code == 0, res.output
    assert "check_rotation_tracked" in res.output and "known failure" in res.output
    plugin = tmp_path / "frozen.py"
    plugin.write_text(PLUGIN.format(name="t-frozen").replace("return tilt_from_acc(s.acc)",
                                                             "return np.tile([1.0, 0, 0, 0], (s.n, 1))"))
    res = _cli("estimators", "--plugin", str(plugin), "--check", "t-frozen")
    assert res.returncode == 1
    assert "FAIL" in res.stdout and "check_static_tilt" in res.stdout and "t-frozen fails:" in res.stderr


def test_the_suite_checks_builtin_estimators_unless_asked(monkeypatch):
    from imubench.estimators.checks import default_check_names
    REGISTRY.register("t-userplugin")(InstanceFilter)
    try:
        monkeypatch.delenv("IMUBENCH_CHECK_PLUGINS", raising=False)
        names = default_check_names()
        assert "madgwick" in names and "modela" in names and "t-userplugin" not in names
        monkeypatch.setenv("IMUBENCH_CHECK_PLUGINS", "1")
        assert "t-userplugin" in default_check_names()
    finally:
        REGISTRY.unregister("t-userplugin")
        InstanceFilter.name = ""


def test_q0_broad_is_broads_initial_state():
    from imubench.datasets import load_dataset
    from imubench.estimators import get_estimator
    from imubench.estimators.classical.conventions import broad_initial_quat
    tr = next(t for t in load_dataset("synthetic") if t.mag is not None)
    q0 = tuple(broad_initial_quat(tr.acc[0], tr.mag[0]))
    for name in ("mahony9d", "madgwick9d", "cf9d"):
        a = get_estimator(name, q0="broad").estimate(tr)
        b = get_estimator(name, q0=q0).estimate(tr)
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, get_estimator(name).estimate(tr))


def test_broad_9d_table_reproduces_from_the_cli(shared_data, tmp_path):
    """BROAD's published Mahony 9D errors (K_p = 0.74, K_i = 0.0012) from one command line."""
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["run", "-e", "mahony9d", "-d", "broad", "--data-root", str(shared_data),
                                    "--set", "mahony9d.kp=0.74", "--set", "mahony9d.ki=0.0012",
                                    "--set", "mahony9d.q0=broad", "--out", str(out), "-q", "-j", "2"])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out / "metrics.csv")
    pub = json.loads((shared_data / "broad" / "published" / "results_mahony_average_rmse.json").read_text())["trials"]
    assert len(df) == 24
    for r in df.itertuples():
        p = pub[r.trial]["tagp_parameters"]
        for ours, key in ((r.total, "total_rmse_deg"), (r.heading, "heading_rmse_deg"),
                          (r.inclination, "inclination_rmse_deg")):
            assert abs(ours - p[key]) < 0.01, (r.trial, key, ours, p[key])


def test_an_instance_of_an_interactive_class_runs_in_this_process(tmp_path):
    code = textwrap.dedent(f'''
        import warnings
        import imubench
        from imubench.estimators import Estimator
        from imubench.estimators.floors import tilt_from_acc

        class Typed(Estimator):
            def __init__(self):
                pass
            def _estimate(self, s):
                return tilt_from_acc(s.acc)

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            df = imubench.run([Typed()], "synthetic", trials={TRIAL!r}, out={str(tmp_path / "r")!r})
        print(df["status"].tolist(), [str(w.message) for w in caught])
    ''')
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("['ok']") and "running in this process (executor='serial')" in res.stdout
