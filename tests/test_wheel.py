"""The wheel carries every file the package reads at run time: built from a copy of the source tree,
its file list holds each data file of the package (weights, catalogue, JSON), and unpacked outside
the checkout it finds the built-in catalogue and loads every shipped checkpoint.
(.ci/wheel-smoke installs the wheel with its dependencies and runs from it.)"""
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from importlib import import_module
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "imubench"
#: modules that locate files through ``__file__`` outside the package: reads of a checkout only
CHECKOUT_ONLY = {"imubench/runner/provenance.py": "git commit of the checkout (None in an install)",
                 "imubench/core/plugins.py": "the user's plugin files, by their own paths (no package data)",
                 "imubench/runner/api.py": "whether __main__ has a file (can a worker import a class?); reads none"}
#: ``Path(__file__)`` or ``importlib.resources.files(...)``: how a module finds its package data
LOCATES_FILES = re.compile(r"\b__file__\b|(?<![\w])files\(")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """imubench's wheel, built (no dependencies, no build isolation: nothing downloads) from a
    copy of pyproject.toml, README.md and imubench/ (symlinks resolved, no caches)."""
    pytest.importorskip("setuptools", reason="the wheel's build backend (test extra: setuptools)")
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    shutil.copytree(PKG, src / "imubench", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                          "--no-index", "-w", str(tmp / "dist"), str(src)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    (path,) = (tmp / "dist").glob("imubench-*.whl")
    return path


def _package_data() -> list[str]:
    """Every file of the source package that is not Python code (wheel paths)."""
    out = []
    for p in sorted(PKG.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".py", ".pyc"):
            out.append(p.relative_to(REPO).as_posix())
    return out


def test_wheel_lists_every_package_data_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    data = _package_data()
    assert any(n.endswith(".pt") for n in data)          # the shipped weights at least
    missing = [n for n in data if n not in names]
    assert not missing, f"not in the wheel (pyproject.toml [tool.setuptools.package-data]): {missing}"


def test_every_file_a_module_locates_is_in_the_wheel(wheel):
    """A module that finds files through ``__file__`` or ``files(`` names them in module-level
    ``Path`` constants inside the package (e.g. ``WEIGHTS_DIR``), and each is in the wheel."""
    names = set(zipfile.ZipFile(wheel).namelist())
    locating = sorted(p.relative_to(REPO).as_posix() for p in PKG.rglob("*.py")
                      if LOCATES_FILES.search(p.read_text(encoding="utf-8")))
    assert "imubench/estimators/learned/models.py" in locating
    for rel in locating:
        if rel in CHECKOUT_ONLY:
            continue
        module = import_module(rel[:-3].replace("/", "."))
        paths = [Path(v).resolve() for v in vars(module).values() if isinstance(v, Path)]
        inside = [p.relative_to(REPO).as_posix() for p in paths if p.is_relative_to(PKG)]
        assert inside, f"{rel} locates files through __file__ but names none inside the package"
        for p in inside:
            assert p in names or any(n.startswith(p + "/") for n in names), f"{rel}: {p} is not in the wheel"


def test_unpacked_wheel_finds_its_catalogue_and_weights(wheel, tmp_path):
    """From the unpacked wheel, in a folder that is not the checkout: the catalogue has every
    dataset of the checkout's datasets.toml (same citation and splits), and every shipped
    checkpoint loads."""
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    weights = sorted(p.stem for p in (PKG / "estimators" / "learned" / "weights").glob("*.pt"))
    script = textwrap.dedent(f"""
        import json, tomllib
        import imubench
        from imubench.datasets.config import dataset_entry
        from imubench.estimators import get_estimator
        assert imubench.__file__.startswith({str(site)!r}), imubench.__file__
        with open({str(REPO / "datasets.toml")!r}, "rb") as fh:
            expected = tomllib.load(fh)["datasets"]
        wrong = [n for n, e in expected.items()
                 if {{k: dataset_entry(n).get(k) for k in ("citation", "splits")}} !=
                    {{k: e.get(k) for k in ("citation", "splits")}}]
        loaded = [w for w in {weights!r} if get_estimator(w).metadata]
        print(json.dumps({{"datasets": len(expected), "wrong": wrong, "loaded": loaded}}))
    """)
    env = {k: v for k, v in os.environ.items() if not k.startswith("IMUBENCH_")}
    env["PYTHONPATH"] = str(site)
    res = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["datasets"] >= 5 and out["wrong"] == [], f"catalogue entries not found in the installed package: {out}"
    assert out["loaded"] == weights and len(weights) >= 5
