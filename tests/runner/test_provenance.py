"""The one home of git and code-version helpers: the result cache's estimator code version and the
training checkpoints' source version, on a throw-away git checkout."""
import subprocess

import pytest

from imubench.estimators.base import get_estimator
from imubench.runner import provenance


def git(root, *args):
    subprocess.run(["git", "-C", str(root), "-c", "user.name=t", "-c", "user.email=t@t", *args],
                   check=True, capture_output=True)


@pytest.fixture
def checkout(tmp_path, monkeypatch):
    """A fake imubench checkout with two sub-packages, committed once."""
    for sub in ("training", "estimators/learned"):
        (tmp_path / "imubench" / sub).mkdir(parents=True)
        (tmp_path / "imubench" / sub / "a.py").write_text(f"# {sub}\n")
    (tmp_path / "imubench" / "other.py").write_text("x = 1\n")
    monkeypatch.setattr(provenance, "_ROOT", tmp_path)
    return tmp_path


def test_source_version_outside_git_has_no_git_keys(checkout):
    v = provenance.source_version("training", "estimators/learned")
    assert set(v) == {"imubench", "source_sha256"} and len(v["source_sha256"]) == 16
    assert provenance.git_head() is None and provenance.git_commit() is None and provenance.git_dirty() is None
    (checkout / "imubench" / "training" / "a.py").write_text("# changed\n")
    assert provenance.source_version("training", "estimators/learned")["source_sha256"] != v["source_sha256"]
    assert provenance.source_version("estimators/learned")["source_sha256"] != v["source_sha256"]


def test_git_commit_and_dirty_flags(checkout):
    git(checkout, "init", "-q")
    git(checkout, "add", ".")
    git(checkout, "commit", "-qm", "one")
    head = subprocess.run(["git", "-C", str(checkout), "rev-parse", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    assert provenance.git_head() == head and provenance.git_commit() == head
    v = provenance.source_version("training")
    assert v["git_commit"] == head and v["git_dirty"] is False
    (checkout / "imubench" / "training" / "new.py").write_text("")       # untracked, in the sub-package
    assert provenance.source_version("training")["git_dirty"] is True
    assert provenance.git_commit() == head                                 # the tree ignores untracked files
    assert provenance.source_version("estimators/learned")["git_dirty"] is False
    (checkout / "imubench" / "other.py").write_text("x = 2\n")            # tracked, outside the sub-package
    assert provenance.git_commit() == head + "+dirty" and provenance.git_dirty(["imubench/training"]) is False
    assert provenance.source_version("estimators/learned")["git_dirty"] is False


def test_estimator_code_version_hashes_its_class_and_the_package_code(monkeypatch):
    """An edit of any module a job runs through (the metrics included) changes the package code
    hash (tests/runner/test_cache_key.py edits a copy of the package); here that hash is faked."""
    est = get_estimator("madgwick")
    v = provenance.code_version(est)
    assert len(v) == 16 and v == provenance.code_version(get_estimator("madgwick", beta=0.3))
    assert v != provenance.code_version(get_estimator("ekf"))
    monkeypatch.setattr(provenance, "code_hash", lambda: "metrics-edited")
    assert provenance.code_version(est) != v
