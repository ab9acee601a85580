"""`imubench datasets list` and `info` on fixture data roots."""
import published_layouts as layouts
from click.testing import CliRunner

from imubench.cli import main

WIDE = {"COLUMNS": "250"}


def fixture_root(tmp_path):
    m = layouts.motion(100.0, 8.0, seed=21)
    layouts.write_repoimu_tstick(tmp_path / "repoimu", "TStick_Test08_Trial3", m, layouts.rotation((1, 0, 0), 2.0))
    layouts.write_repoimu_tstick(tmp_path / "repoimu", "TStick_Test03_Trial2", m, layouts.rotation((1, 0, 0), 2.0))
    layouts.write_broad(tmp_path / "broad", "33_disturbed_attached_magnet_2cm", m, 100.0, "mat")
    return tmp_path


def test_list_shows_registered_present_and_counts(tmp_path):
    root = fixture_root(tmp_path)
    for args in (["datasets", "--data-root", str(root)], ["datasets", "list", "--data-root", str(root)]):
        res = CliRunner().invoke(main, args, env=WIDE)
        assert res.exit_code == 0, res.output
        rows = {ln.split("│")[1].strip(): ln for ln in res.output.splitlines() if ln.count("│") > 4}
        for name in ("broad", "repoimu", "sassari", "oxiod", "ridi", "ronin", "euroc", "tumvi", "synthetic"):
            assert name in rows, name
        assert "yes" in rows["repoimu"] and "│ 2 " in rows["repoimu"] and "│ 1 " in rows["broad"]
        assert "no" in rows["euroc"] and "yes" in rows["synthetic"] and "│ 13 " in rows["synthetic"]


def test_info_shows_catalogue_splits_and_trials(tmp_path):
    root = fixture_root(tmp_path)
    res = CliRunner().invoke(main, ["datasets", "info", "repoimu", "--data-root", str(root)], env=WIDE)
    assert res.exit_code == 0, res.output
    out = res.output
    assert "Szczęsna" in out and "licence" in out and "github.com/agnieszkaszczesna/RepoIMU" in out
    assert "train (1)" in out and "test (1)" in out
    assert "TStick_Test03_Trial2" in out and "│ 5 " in out and "800" in out and "100.0" in out and "acc gyr mag" in out
    res = CliRunner().invoke(main, ["datasets", "info", "euroc", "--data-root", str(root)], env=WIDE)
    assert res.exit_code == 0 and "not present locally" in res.output and "V1_01_easy.zip" in res.output


def test_unknown_dataset_exits_2_with_valid_names(tmp_path):
    res = CliRunner().invoke(main, ["datasets", "info", "borad", "--data-root", str(tmp_path)])
    assert res.exit_code == 2 and "Did you mean broad" in res.output


def _euroc_with_bias(tmp_path):
    """A EuRoC fixture whose gyro carries the ground truth's bias b_w_RS_S (0.08 rad/s about z)."""
    import numpy as np
    m = layouts.motion(200.0, 12.0, seed=8)
    b_w = np.array([-0.002, 0.021, 0.077])
    seq = tmp_path / "euroc" / "V2_01_easy"
    layouts.write_imu0(seq, layouts.Motion(m.t, m.q, m.gyr + b_w, m.acc, m.mag))
    layouts.write_euroc_gt(seq, m, b_w=np.tile(b_w, (len(m.t), 1)), b_a=np.zeros(3))
    return tmp_path


def test_dataset_option_from_the_command_line(tmp_path, monkeypatch):
    """`--dataset-option euroc.subtract_bias=true`: the option reaches the adapter (gyro integration
    loses the bias' drift), is recorded in the manifest (and `--resume` keeps it), is part of the
    cache key (the raw run after it is not served from the cache); a bad key lists the valid ones."""
    import json

    import pandas as pd
    monkeypatch.setenv("IMUBENCH_CACHE", str(tmp_path / "cache"))
    root = _euroc_with_bias(tmp_path / "data")
    base = ["run", "-e", "gyro", "-d", "euroc", "--data-root", str(root), "--executor", "serial", "-q"]
    res = CliRunner().invoke(main, [*base, "--dataset-option", "euroc.subtract_bias=true", "--out",
                                    str(tmp_path / "debiased")], env=WIDE)
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, [*base, "--out", str(tmp_path / "raw")], env=WIDE)
    assert res.exit_code == 0, res.output
    assert "1 jobs (0 from cache" in res.output
    debiased, raw = (pd.read_csv(tmp_path / d / "metrics.csv")["inclination"].iloc[0] for d in ("debiased", "raw"))
    assert debiased < 0.5 < 2.0 < raw                       # 12 s of 0.08 rad/s drift, gone with the bias
    man = json.loads((tmp_path / "debiased" / "manifest.json").read_text())
    assert man["config"]["dataset_options"] == {"euroc": {"subtract_bias": True}}
    assert "euroc.subtract_bias=true" in man["command"]
    res = CliRunner().invoke(main, ["run", "--resume", str(tmp_path / "debiased"), "-q"], env=WIDE)
    assert res.exit_code == 0 and "1 jobs (1 from cache" in res.output, res.output
    assert pd.read_csv(tmp_path / "debiased" / "metrics.csv")["inclination"].iloc[0] == debiased
    for option, message in (("euroc.nosuch=1", "unknown option(s) nosuch; valid options (current values): "
                                               "subtract_bias=False"),
                            ("euroc.subtract_bias=yes", "subtract_bias: expected a bool like False, got 'yes'"),
                            ("broad.format=mat", "dataset options given for dataset(s) not in the run: broad"),
                            ("euroc", "expects DATASET.KEY=VALUE")):
        res = CliRunner().invoke(main, [*base, "--dataset-option", option], env=WIDE)
        assert res.exit_code == 2 and message in " ".join(res.output.split()), (option, res.output)
    res = CliRunner().invoke(main, ["run", "-e", "gyro", "-d", "synthetic", "--dataset-option", "synthetic.x=1"])
    assert res.exit_code == 2 and "dataset 'synthetic' has no options" in res.output
    res = CliRunner().invoke(main, ["datasets", "info", "euroc", "--data-root", str(root), "--no-trials"], env=WIDE)
    assert "options: subtract_bias=False (change one: --dataset-option euroc.subtract_bias=VALUE)" in res.output
    res = CliRunner().invoke(main, ["datasets", "verify", "euroc", "--data-root", str(root), "--no-checksums",
                                    "--dataset-option", "euroc.subtract_bias=true"], env=WIDE)
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["sweep", "-e", "gyro", "-d", "euroc", "--data-root", str(root), "--vary",
                                    "rate=100", "--dataset-option", "euroc.subtract_bias=true", "--executor", "serial",
                                    "-q", "--out", str(tmp_path / "sweep")], env=WIDE)
    assert res.exit_code == 0, res.output
    man = json.loads((tmp_path / "sweep" / "manifest.json").read_text())
    assert man["config"]["dataset_options"] == {"euroc": {"subtract_bias": True}}
    res = CliRunner().invoke(main, ["tune", "-e", "madgwick", "-d", "euroc", "--data-root", str(root), "--grid",
                                    "beta=0.02,0.1", "--dataset-option", "euroc.subtract_bias=true", "-q"], env=WIDE)
    assert res.exit_code == 0, res.output
