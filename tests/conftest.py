"""Shared fixtures. Real data is found at ../shared/data (or $IMUBENCH_DATA); tests that need
it skip with a visible reason when it is absent."""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
# rich sizes tables to the terminal; a fixed wide width keeps CLI output (and tests) stable
os.environ.setdefault("COLUMNS", "200")

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def _shared_root() -> Path | None:
    env = os.environ.get("IMUBENCH_DATA")
    for cand in ([Path(env)] if env else []) + [SHARED_DATA]:
        if cand.is_dir():
            return cand
    return None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real-data root (BROAD under broad/, RepoIMU under repoimu/); skips when absent."""
    root = _shared_root()
    if root is None:
        pytest.skip(f"real data not found at {SHARED_DATA} (or $IMUBENCH_DATA): real-data test skipped")
    return root


@pytest.fixture(scope="session")
def synthetic_trials():
    from imubench.datasets import load_dataset
    return load_dataset("synthetic")


@pytest.fixture(scope="session")
def short_trial():
    """20 s at 50 Hz of slow rotation without linear acceleration (5 s rest first)."""
    from imubench.datasets.synthetic import TrialSpec, generate_trial
    return generate_trial(TrialSpec("short", 50.0, 20.0, 30.0, (0.05, 0.3), 0.0, ("test",)), 1)


@pytest.fixture(scope="session")
def moving_trial():
    """12 s at 100 Hz of combined rotation and translation."""
    from imubench.datasets.synthetic import TrialSpec, generate_trial
    return generate_trial(TrialSpec("moving", 100.0, 12.0, 60.0, (0.1, 1.0), 2.0, ("test",)), 2)


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """Keep the result cache of the test session out of the user's home."""
    old = os.environ.get("IMUBENCH_CACHE")
    os.environ["IMUBENCH_CACHE"] = str(tmp_path_factory.mktemp("imubench-cache"))
    yield
    if old is None:
        os.environ.pop("IMUBENCH_CACHE", None)
    else:
        os.environ["IMUBENCH_CACHE"] = old


@pytest.fixture
def make_plugin(tmp_path):
    """Install a throw-away plugin distribution: ``make_plugin(module, source, entry_points)``
    writes ``module.py`` and a dist-info with ``entry_points`` ({group: {name: "module:Attr"}})
    into a site folder and returns an environment whose PYTHONPATH puts it first (for
    subprocesses and spawned workers)."""
    site = tmp_path / "plugin-site"

    def make(module: str, source: str, entry_points: dict[str, dict[str, str]]) -> dict[str, str]:
        site.mkdir(exist_ok=True)
        (site / f"{module}.py").write_text(source)
        dist = site / f"{module}-0.1.dist-info"
        dist.mkdir()
        (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module.replace('_', '-')}\nVersion: 0.1\n")
        (dist / "entry_points.txt").write_text("".join(
            f"[{group}]\n" + "".join(f"{n} = {t}\n" for n, t in eps.items()) + "\n"
            for group, eps in entry_points.items()))
        return dict(os.environ, PYTHONPATH=str(site) + os.pathsep + os.environ.get("PYTHONPATH", ""))

    make.site = site
    return make
