"""package_version: the same strings as importlib.metadata, for every installed distribution."""
from importlib.metadata import distributions

from imubench.core import versions


def test_every_installed_distribution_matches_importlib_metadata(monkeypatch):
    monkeypatch.setattr(versions, "_VERSIONS", {})
    dists = list(distributions())
    assert len(dists) > 10
    for dist in dists:
        assert versions.package_version(dist.metadata["Name"]) == dist.version, dist.metadata["Name"]


def test_absent_distribution_is_none(monkeypatch):
    monkeypatch.setattr(versions, "_VERSIONS", {})
    assert versions.package_version("no-such-distribution-imubench") is None


def test_metadata_without_a_version_field_falls_back(monkeypatch):
    class Dist:
        version = "9.9"

        def read_text(self, name):
            return "Metadata-Version: 2.1\nName: x\n\nVersion: 1.0 (in the body, not the header)\n"

    monkeypatch.setattr(versions, "_VERSIONS", {})
    monkeypatch.setattr(versions, "distribution", lambda name: Dist())
    assert versions.package_version("x") == "9.9"
