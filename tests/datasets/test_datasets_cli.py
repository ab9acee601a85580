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
