"""The result cache's key covers everything that determines a result (issue 14 §1): the imubench
code a job runs through (helpers, metrics, not only the estimator's module), the versions of the
packages the estimator declares, a checkpoint's bytes, the data; and numba never serves a
kernel compiled from other source. Code edits are made on a throw-away copy of the package."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from imubench.core import codehash
from imubench.estimators.base import get_estimator
from imubench.runner import provenance
from imubench.runner.execute import cache_key
from imubench.runner.plan import EstimatorSpec, Job, TrialRef

PACKAGE = Path(codehash.__file__).resolve().parents[1]
HELPER = ("estimators/classical/_common.py", "return c, sc * gx, sc * gy, sc * gz",
          "return c, 2.0 * sc * gx, 2.0 * sc * gy, 2.0 * sc * gz")


@pytest.fixture
def package_copy(tmp_path):
    """A copy of the imubench package (sources only) under ``tmp_path/src``."""
    dst = tmp_path / "src" / "imubench"
    shutil.copytree(PACKAGE, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pt"))
    return dst


def edit(package: Path, rel: str, old: str, new: str) -> None:
    path = package / rel
    text = path.read_text()
    assert old in text, f"{rel} no longer contains {old!r}: update the test"
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("rel, old, new", [
    HELPER,
    ("core/fastmetrics.py", "r2d = 180.0 / math.pi", "r2d = 180.0 / math.pi * 1.5"),
    ("core/metrics.py", '"""', '"""edited '),
    ("runner/execute.py", "UNIT_TOL = 1e-6", "UNIT_TOL = 1e-3"),
    ("transforms.py", '"""', '"""edited '),
], ids=["helper", "fastmetrics", "metrics", "runner", "transforms"])
def test_editing_code_a_job_runs_through_changes_the_code_hash(package_copy, rel, old, new):
    before = codehash.source_hash(package_copy)
    assert before == codehash.source_hash(PACKAGE)
    edit(package_copy, rel, old, new)
    assert codehash.source_hash(package_copy) != before


def test_code_above_the_runner_does_not_change_the_code_hash(package_copy):
    """report/cli/… are never imported by a job (tests/test_architecture.py): editing them keeps the cache."""
    from tests.test_architecture import LAYERS

    assert set(codehash.UPPER_UNITS) == {u for u, layer in LAYERS.items() if layer > LAYERS["runner"]}
    before = codehash.source_hash(package_copy)
    (package_copy / "report" / "render.py").write_text("# edited\n")
    (package_copy / "cli" / "run.py").write_text("# edited\n")
    assert codehash.source_hash(package_copy) == before


def _job(name: str, **params) -> Job:
    return Job(EstimatorSpec(name, tuple(sorted(params.items()))), TrialRef("synthetic", "static_tilted_100hz", None))


def test_cache_key_follows_the_code_hash(monkeypatch):
    job, est = _job("cf"), get_estimator("cf")
    key = cache_key(job, est, "fp")
    assert key == cache_key(job, get_estimator("cf"), "fp") and key != cache_key(job, est, "other data")
    monkeypatch.setattr(provenance, "code_hash", lambda: "0" * 16)
    assert cache_key(job, est, "fp") != key


@pytest.mark.parametrize("name, package", [("vqf", "vqf"), ("madgwick", "numba"), ("madgwick", "numpy"),
                                           ("riann", "onnxruntime"), ("riann", "riann"), ("modela", "torch"),
                                           ("ahrs-cf", "ahrs")])
def test_upgrading_a_declared_package_changes_the_key(monkeypatch, name, package):
    job, est = _job(name), get_estimator(name)
    if name in ("riann", "modela"):  # keep the checkpoint out of this test
        monkeypatch.setattr(type(est), "cache_token", lambda self: "weights")
    assert package in provenance.result_packages(type(est))
    key = cache_key(job, est, "fp")
    real = provenance.package_version
    monkeypatch.setattr(provenance, "package_version", lambda p: "99.0" if p == package else real(p))
    assert cache_key(job, est, "fp") != key


def test_an_undeclared_package_leaves_the_key(monkeypatch):
    job, est = _job("madgwick"), get_estimator("madgwick")
    key = cache_key(job, est, "fp")
    real = provenance.package_version
    monkeypatch.setattr(provenance, "package_version", lambda p: "99.0" if p == "torch" else real(p))
    assert cache_key(job, est, "fp") == key


def test_checkpoint_content_changes_the_key(tmp_path):
    from imubench.estimators.learned.models import shipped_weights

    ckpt = tmp_path / "modela.pt"
    shutil.copyfile(shipped_weights("modela"), ckpt)
    job, est = _job("modela", weights=str(ckpt)), get_estimator("modela", weights=str(ckpt))
    key = cache_key(job, est, "fp")
    assert key == cache_key(job, get_estimator("modela", weights=str(ckpt)), "fp")
    shutil.copyfile(shipped_weights("gru"), ckpt)      # same path, other weights (retrained in place)
    assert cache_key(job, get_estimator("modela", weights=str(ckpt)), "fp") != key


def test_estimators_have_their_own_code_version():
    est = get_estimator("madgwick")
    v = provenance.code_version(est)
    assert len(v) == 16 and v == provenance.code_version(get_estimator("madgwick", beta=0.3))
    assert v != provenance.code_version(get_estimator("ekf"))


SCRIPT = """
from imubench.datasets.base import get_dataset
from imubench.estimators.base import get_estimator
trial = get_dataset("synthetic").load_trial("slow_rotation_50hz")
print(repr(get_estimator("cf").estimate(trial)[-1].tolist()))
"""


def _cf_in(package: Path, numba_dir: Path) -> str:
    env = dict(os.environ, PYTHONPATH=str(package.parent), IMUBENCH_NUMBA_CACHE=str(numba_dir),
               NUMBA_CACHE_DIR=str(numba_dir / "numba-own"))
    res = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, cwd=package.parent,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def test_numba_never_serves_a_kernel_compiled_from_other_source(package_copy, tmp_path):
    """cf.py unchanged, the helper it calls edited: the kernel is recompiled (numba's own cache
    checks only cf.py and served the old machine code)."""
    cache = tmp_path / "kernels"
    before = _cf_in(package_copy, cache)
    edit(package_copy, *HELPER)
    after = _cf_in(package_copy, cache)
    assert after != before
    assert after == _cf_in(package_copy, tmp_path / "fresh-kernels")
