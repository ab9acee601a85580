"""Dataset catalogues: the built-in one shipped inside the package, then $IMUBENCH_CATALOG,
./imubench.toml and --catalog, later entries overriding earlier ones; `datasets add`; runs that
record their catalogues (spawned workers, --resume from elsewhere, plot)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import table_files
from click.testing import CliRunner

from imubench.cli import main
from imubench.core.errors import UsageError
from imubench.datasets import config, get_dataset, list_datasets

REPO = Path(__file__).resolve().parents[2]
WIDE = {"COLUMNS": "250"}
WIDER = {"COLUMNS": "500"}


@pytest.fixture(autouse=True)
def isolated(tmp_path, monkeypatch):
    monkeypatch.delenv("IMUBENCH_CATALOG", raising=False)
    monkeypatch.delenv("IMUBENCH_DATASETS_TOML", raising=False)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    yield work
    config.use_catalogs(())


@pytest.fixture(scope="module")
def trial():
    return table_files.synthetic_trial(600)


def recording(folder: Path, trial, name: str = "walk") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    table_files.trial_frame(trial).to_csv(folder / f"{name}.csv", index=False)
    return folder / f"{name}.csv"


def listing(output: str) -> dict[str, str]:
    """``{dataset: its row's text}``, a row's folded lines joined and all whitespace removed (the
    table's width depends on the terminal)."""
    rows: dict[str, list[list[str]]] = {}
    last = None
    for ln in output.splitlines():
        if ln.count("│") <= 5:
            continue
        cells = [c.strip() for c in ln.split("│")[1:-1]]
        if cells[0]:
            last = cells[0]
            rows[last] = [[c] for c in cells]
        elif last is not None:
            for acc, c in zip(rows[last], cells, strict=True):
                acc.append(c)
    return {name: "│".join("".join("".join(parts).split()) for parts in cols) for name, cols in rows.items()}


def squeeze(text: str) -> str:
    return "".join(text.split())


# -- the built-in catalogue ------------------------------------------------------------------------------------
def test_builtin_catalogue_is_package_data_and_one_copy():
    """imubench/datasets.toml is what the package reads; in a checkout it is a symlink to the top-level file."""
    assert config.BUILTIN == REPO / "imubench" / "datasets.toml" and config.builtin_path() == config.BUILTIN
    assert config.BUILTIN.is_symlink() and config.BUILTIN.resolve() == (REPO / "datasets.toml").resolve()
    assert config.catalogs()[0].builtin and config.catalogs()[0].origin == "built-in"
    assert config.configured_data_root() == (REPO / "data").resolve()   # relative to the top-level file


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_a_built_wheel_carries_the_catalogue_and_reads_it(tmp_path):
    """Build a wheel from a copy of the source, install it elsewhere, and ask it for BROAD's splits
    (before: the installed package read datasets.toml from a source tree it does not have)."""
    pytest.importorskip("setuptools")
    src = tmp_path / "src"
    files = subprocess.run(["git", "ls-files", "pyproject.toml", "README.md", "datasets.toml", "imubench"],
                           cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    for rel in files:
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        if (REPO / rel).is_symlink():
            os.symlink(os.readlink(REPO / rel), src / rel)
        elif (REPO / rel).is_file():
            shutil.copy2(REPO / rel, src / rel)
    out = tmp_path / "whl"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", str(src),
                    "-w", str(out)], check=True, capture_output=True, cwd=tmp_path)
    [wheel] = out.glob("imubench-*.whl")
    with zipfile.ZipFile(wheel) as z:
        assert z.read("imubench/datasets.toml") == (REPO / "datasets.toml").read_bytes()
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, capture_output=True)
    code = ("from imubench.datasets import config, get_dataset\n"
            "ad = get_dataset('broad', '/nowhere')\n"
            "print(config.BUILTIN.is_file(), config.configured_data_root(), ad.entry['splits']['test'][:3])\n")
    env = {k: v for k, v in os.environ.items() if k not in ("IMUBENCH_CATALOG", "IMUBENCH_DATASETS_TOML")}
    env["PYTHONPATH"] = str(site)
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    # the installed package has no data folder of its own: no data root from the built-in catalogue
    assert res.stdout.split() == ["True", "None", "[9,", "10,", "11]"]


# -- the order of catalogues -----------------------------------------------------------------------------------
def test_order_builtin_env_local_then_option_later_wins(tmp_path, isolated, monkeypatch, trial):
    a, b, opt = tmp_path / "a.toml", tmp_path / "b.toml", tmp_path / "opt.toml"
    for p, folder in ((a, "ra"), (b, "rb"), (opt, "ro")):
        table_files.write_catalogue(p, "mine", folder, table_files.CSV_OPTIONS)
        recording(tmp_path / folder, trial, f"from_{folder}")
    (tmp_path / "rb" / "only_b.csv").write_text((tmp_path / "rb" / "from_rb.csv").read_text())
    table_files.write_catalogue(isolated / "imubench.toml", "local", "rl", table_files.CSV_OPTIONS)
    recording(isolated / "rl", trial)
    monkeypatch.setenv("IMUBENCH_CATALOG", os.pathsep.join([str(a), str(b)]))
    assert get_dataset("mine").trial_names() == ["from_rb", "only_b"]       # b after a
    assert get_dataset("local").path == isolated / "rl"                      # relative to ./imubench.toml
    assert [c.origin for c in config.catalogs()] == ["built-in", "$IMUBENCH_CATALOG", "$IMUBENCH_CATALOG",
                                                "./imubench.toml"]
    # a local entry overrides the environment's, --catalog overrides both
    table_files.write_catalogue(isolated / "imubench.toml", "mine", "../ra", table_files.CSV_OPTIONS)
    assert get_dataset("mine").trial_names() == ["from_ra"]
    config.use_catalogs([opt])
    assert get_dataset("mine").trial_names() == ["from_ro"]
    assert config.entry_catalog("mine").origin == "--catalog"
    # and a catalogue may override a built-in entry as a whole
    (tmp_path / "broad.toml").write_text('[datasets.broad]\nadapter = "broad"\npath = "mybroad"\n')
    config.use_catalogs([opt, tmp_path / "broad.toml"])
    assert get_dataset("broad").path == tmp_path / "mybroad" and "splits" not in get_dataset("broad").entry


def test_a_catalogue_named_twice_by_any_path_is_read_once_at_its_first_place(tmp_path, isolated, monkeypatch):
    """The same file through a symbolic link, a hard link or a relative path counts once (its
    first place); a copy is another file; an edit is seen at the next call."""
    cat = tmp_path / "cat.toml"
    cat.write_text('[datasets.mine]\nadapter = "table"\npath = "one"\n')
    (tmp_path / "link.toml").symlink_to(cat)
    os.link(cat, tmp_path / "hard.toml")
    shutil.copy(cat, tmp_path / "copy.toml")
    monkeypatch.setenv("IMUBENCH_CATALOG", str(tmp_path / "link.toml"))
    config.use_catalogs([cat, tmp_path / "hard.toml", Path(os.path.relpath(cat)), tmp_path / "copy.toml"])
    assert [(c.origin, c.path.name) for c in config.catalogs()] == [
        ("built-in", "datasets.toml"), ("$IMUBENCH_CATALOG", "link.toml"), ("--catalog", "copy.toml")]
    cat.write_text('[datasets.mine]\nadapter = "table"\npath = "two"\n')
    os.utime(cat, ns=(cat.stat().st_atime_ns, cat.stat().st_mtime_ns + 10**9))
    assert config.catalogs()[1].data["datasets"]["mine"]["path"] == "two"


def test_missing_catalogue_files_are_usage_errors(tmp_path, monkeypatch):
    with pytest.raises(UsageError, match="--catalog .*nope.toml: file not found"):
        config.use_catalogs([tmp_path / "nope.toml"])
    monkeypatch.setenv("IMUBENCH_CATALOG", str(tmp_path / "gone.toml"))
    with pytest.raises(UsageError, match=r"\$IMUBENCH_CATALOG: catalogue file not found: .*gone.toml"):
        list_datasets()
    monkeypatch.delenv("IMUBENCH_CATALOG")
    (tmp_path / "bad.toml").write_text("[datasets.x\n")
    config.use_catalogs([tmp_path / "bad.toml"])
    with pytest.raises(UsageError, match="bad.toml: invalid TOML"):
        list_datasets()


def test_an_entry_may_use_any_adapter_under_its_own_name(tmp_path):
    """A second copy of BROAD, elsewhere, under another name (options and splits of its own)."""
    import published_layouts as layouts
    layouts.write_broad(tmp_path / "copy", "02_undisturbed_slow_rotation_B", layouts.motion(100.0, 3.0, seed=3), 100.0,
                        "mat")
    (tmp_path / "c.toml").write_text('[datasets.mybroad]\nadapter = "broad"\npath = "copy"\n'
                                     '[datasets.mybroad.options]\nformat = "mat"\n[datasets.mybroad.splits]\n'
                                     'test = [2]\n[datasets.odd]\nadapter = "nosuch"\n')
    config.use_catalogs([tmp_path / "c.toml"])
    ad = get_dataset("mybroad")
    assert ad.name == "mybroad" and ad.trials("test") == ["02_undisturbed_slow_rotation_B"]
    assert ad.load_trial("02_undisturbed_slow_rotation_B").key == "mybroad/02_undisturbed_slow_rotation_B"
    assert ad.with_options(format="hdf5").name == "mybroad" and get_dataset("broad").name == "broad"
    from imubench.core.names import UnknownNameError
    with pytest.raises(UnknownNameError, match=r"unknown dataset adapter \(in .*c.toml \[datasets.odd\]\) 'nosuch'"):
        get_dataset("odd")


def test_legacy_datasets_toml_variable_still_replaces_the_builtin(tmp_path, monkeypatch):
    (tmp_path / "datasets.toml").write_text('[settings]\ndata_root = "here"\n[datasets.broad]\nadapter = "broad"\n'
                                            'path = "b"\n')
    monkeypatch.setenv("IMUBENCH_DATASETS_TOML", str(tmp_path / "datasets.toml"))
    assert config.catalogs()[0].builtin and config.catalogs()[0].origin == "$IMUBENCH_DATASETS_TOML"
    assert config.configured_data_root() == tmp_path / "here"
    assert get_dataset("broad").path == tmp_path / "here" / "b"              # under the data root, as before
    assert "repoimu" not in list_datasets() or config.dataset_entry("repoimu") == {}


# -- the command line ------------------------------------------------------------------------------------------
def test_list_says_where_each_entry_comes_from(tmp_path, isolated, trial):
    table_files.write_catalogue(isolated / "imubench.toml", "local", "rec", table_files.CSV_OPTIONS)
    recording(isolated / "rec", trial)
    other = table_files.write_catalogue(tmp_path / "other.toml", "synthetic", "x", table_files.CSV_OPTIONS)
    res = CliRunner().invoke(main, ["datasets", "list", "--catalog", str(other)], env=WIDER)
    assert res.exit_code == 0, res.output
    rows = listing(res.output)
    assert "built-in" in rows["broad"] and squeeze(f"./imubench.toml {isolated / 'imubench.toml'}") in rows["local"]
    assert "│yes│1│" in rows["local"]
    assert squeeze(f"--catalog {other} (overrides built-in)") in rows["synthetic"]
    # the option is scoped to its command
    res = CliRunner().invoke(main, ["datasets"], env=WIDER)
    assert "built-in" in listing(res.output)["synthetic"]
    res = CliRunner().invoke(main, ["datasets", "--catalog", str(other)], env=WIDER)
    assert "--catalog" in listing(res.output)["synthetic"]


@pytest.mark.parametrize("command", [["run"], ["sweep"], ["tune"], ["train"], ["plot"], ["datasets"],
                                     ["datasets", "list"], ["datasets", "info"], ["datasets", "verify"],
                                     ["datasets", "fetch"]])
def test_every_command_that_takes_datasets_has_catalog(command):
    res = CliRunner().invoke(main, [*command, "--help"], env=WIDE)
    assert res.exit_code == 0 and "--catalog FILE" in res.output, res.output


def test_datasets_add_writes_the_entry_then_verify_run_and_resume_from_elsewhere(tmp_path, isolated, trial):
    recording(isolated / "recordings", trial)
    args = ["datasets", "add", "mine", "--files", "recordings/*.csv", "--time", "time:ms",
            "--acc", "acc_x,acc_y,acc_z:g", "--gyr", "gyr_x,gyr_y,gyr_z:deg/s", "--mag", "mag_x,mag_y,mag_z:uT",
            "--quat", "qx,qy,qz,qw:xyzw:sensor_to_earth:ENU", "--mask", "moving"]
    res = CliRunner().invoke(main, args, env=WIDE)
    assert res.exit_code == 0, res.output
    assert "wrote [datasets.mine]" in res.output and "1 trial(s): walk" in res.output
    import tomllib
    entry = tomllib.loads((isolated / "imubench.toml").read_text())["datasets"]["mine"]
    assert entry["adapter"] == "table" and entry["path"] == "recordings"
    assert entry["options"] == tomllib.loads(f"[o]\n{table_files.CSV_OPTIONS}")["o"]
    again = CliRunner().invoke(main, args, env=WIDE)
    assert again.exit_code == 2 and "already has [datasets.mine]" in again.output
    res = CliRunner().invoke(main, ["datasets", "verify", "mine"], env=WIDE)
    assert res.exit_code == 0 and "1 trials loaded" in res.output, res.output
    # a run in a spawned worker finds the entry; the manifest records the catalogue
    run_dir = tmp_path / "run"
    res = CliRunner().invoke(main, ["run", "-e", "vqf", "-d", "mine", "--out", str(run_dir), "-j", "1", "-q"], env=WIDE)
    assert res.exit_code == 0, res.output
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["config"]["catalogs"] == [str(isolated / "imubench.toml")]
    first = (run_dir / "metrics.csv").read_text()
    assert "mine,walk,,vqf,ok" in first
    # resumed from a directory without imubench.toml: the recorded catalogue is used
    os.chdir(tmp_path)
    (run_dir / "metrics.csv").unlink()
    res = CliRunner().invoke(main, ["run", "--resume", str(run_dir), "-q", "--executor", "serial"], env=WIDE)
    assert res.exit_code == 0, res.output
    assert "mine,walk,,vqf,ok" in (run_dir / "metrics.csv").read_text()


def test_datasets_add_checks_before_writing(tmp_path, isolated, trial):
    recording(isolated / "rec", trial)
    base = ["datasets", "add", "mine", "--files", "rec/*.csv", "--fs", "50", "--gyr", "gyr_x,gyr_y,gyr_z:deg/s"]
    cases = [
        (base + ["--acc", "acc_x,acc_y,acc_z:mg"], "acc.unit = 'mg'; valid: m/s2, g"),
        (base + ["--acc", "acc_x,acc_y:g"], "--acc 'acc_x,acc_y:g': expected X,Y,Z:UNIT"),
        (base + ["--acc", "acc_x,acc_y,acc_z:g", "--quat", "qw,qx,qy,qz:wxyz:up"], "quat.direction = 'up'"),
        (["datasets", "add", "mine", "--files", "nothing/*.csv", "--fs", "50", "--acc", "a,b,c:g", "--gyr",
          "d,e,f:rad/s"], "--files 'nothing/*.csv': no file matches"),
        (base + ["--acc", "acc_x,acc_y,acc_z:g", "--time", "time:ms"], "give one of --time COL:UNIT and --fs HZ"),
        (["datasets", "add", "broad", "--files", "rec/*.csv", "--fs", "50", "--acc", "a,b,c:g", "--gyr",
          "d,e,f:rad/s"], "'broad' is an imubench dataset or adapter"),
    ]
    for args, message in cases:
        res = CliRunner().invoke(main, args, env=WIDE)
        assert res.exit_code == 2 and message in res.output, (args, res.output)
        assert not (isolated / "imubench.toml").exists() and not list(isolated.glob(".imubench.toml*"))
    res = CliRunner().invoke(main, base + ["--acc", "acc_x,acc_y,acc_z:g", "--axes", "y,x,-z", "--fill", "drop"],
                             env=WIDE)
    assert res.exit_code == 0, res.output
    tr = get_dataset("mine").load_trial("walk")
    assert tr.fs == 50.0 and np.isnan(tr.quat_ref).all()
    np.testing.assert_allclose(tr.acc[:, 2], -trial.acc[:, 2], atol=1e-9)


def test_plot_reads_the_trial_through_the_runs_catalogue(tmp_path, isolated, trial):
    cat = table_files.write_catalogue(tmp_path / "cat.toml", "mine", "rec", table_files.CSV_OPTIONS)
    recording(tmp_path / "rec", trial)
    run_dir = tmp_path / "run"
    res = CliRunner().invoke(main, ["run", "-e", "madgwick", "-d", "mine", "--catalog", str(cat), "--out",
                                    str(run_dir), "--save-estimates", "--executor", "serial", "-q"], env=WIDE)
    assert res.exit_code == 0, res.output
    assert json.loads((run_dir / "manifest.json").read_text())["config"]["catalogs"] == [str(cat)]
    assert "mine" not in list_datasets()           # --catalog ended with its command
    res = CliRunner().invoke(main, ["plot", str(run_dir), "--trial", "walk"], env=WIDE)
    assert res.exit_code == 0, res.output
    assert (run_dir / "timeseries_mine_walk_inclination.png").is_file()


def test_a_missing_folder_names_the_catalogue_that_says_where(tmp_path):
    cat = table_files.write_catalogue(tmp_path / "c.toml", "mine", "gone", table_files.CSV_OPTIONS)
    config.use_catalogs([cat])
    from imubench.datasets import DataNotFoundError
    with pytest.raises(DataNotFoundError, match=rf"dataset 'mine': folder not found: {tmp_path}/gone "
                                                rf"\(path = 'gone' in {cat}\)"):
        get_dataset("mine").trial_names()
    assert not get_dataset("mine").is_present()


def test_fetch_follows_a_user_entry_of_its_own_name_and_folder(tmp_path):
    """`datasets fetch NAME --catalog FILE`: the entry's downloads (a mirror on 127.0.0.1), into
    the entry's folder (relative to its catalogue)."""
    import functools
    import threading
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    import published_layouts as layouts
    src = tmp_path / "src"
    layouts.write_broad(src, "02_undisturbed_slow_rotation_B", layouts.motion(100.0, 3.0, seed=3), 100.0, "mat")
    shutil.make_archive(str(tmp_path / "served" / "mirror"), "zip", src)
    handler = functools.partial(SimpleHTTPRequestHandler, directory=str(tmp_path / "served"))
    handler.log_message = lambda *a: None
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()
    try:
        url = f"http://127.0.0.1:{httpd.server_address[1]}/mirror.zip"
        cat = tmp_path / "cat.toml"
        cat.write_text(f'[datasets.mybroad]\nadapter = "broad"\npath = "mine/broad"\n'
                       f'downloads = [{{ url = "{url}", sha256 = "" }}]\n')
        res = CliRunner().invoke(main, ["datasets", "fetch", "mybroad", "--catalog", str(cat), "--data-root",
                                        str(tmp_path / "root"), "--no-progress"], env=WIDE)
    finally:
        httpd.shutdown()
        httpd.server_close()
    assert res.exit_code == 0, res.output
    assert (tmp_path / "mine" / "broad" / "data_mat" / "02_undisturbed_slow_rotation_B.mat").is_file()
    config.use_catalogs([cat])
    assert get_dataset("mybroad").trial_names() == ["02_undisturbed_slow_rotation_B"]
