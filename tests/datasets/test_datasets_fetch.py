"""`imubench datasets fetch` against a local http.server on 127.0.0.1 (nothing leaves the machine):
download with resume, sha256 verification, and safe extraction of good and malicious archives."""
import hashlib
import io
import stat
import tarfile
import threading
import zipfile
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import published_layouts as layouts
import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.datasets import get_dataset
from imubench.datasets.fetch import (
    ChecksumError,
    Download,
    FetchError,
    FetchUnavailableError,
    UnsafeArchiveError,
    check_archive,
    download,
    extract_archive,
    fetch_dataset,
)


class Server:
    """Serves ``files`` ({path: bytes}) with HTTP Range support; ``cut`` paths lose the connection
    halfway through their first response, ``cut_at`` ({path: n}) after n bytes of it;
    ``no_length`` paths are sent without Content-Length (the end is the closed connection, as
    GitHub's archives are streamed; a Range answer's total is ``*``); ``ignore_range`` answers
    Range requests with 200."""

    def __init__(self):
        self.files, self.cut, self.cut_at, self.no_length, self.requests = {}, set(), {}, set(), []
        self.ignore_range = False
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):
                outer.requests.append((self.path, self.headers.get("Range")))
                data = outer.files.get(self.path)
                if data is None:
                    self.send_error(404, "Not Found")
                    return
                rng = self.headers.get("Range")
                start = int(rng.split("=")[1].split("-")[0]) if rng and not outer.ignore_range else 0
                if start >= len(data) and start:
                    self.send_response(416)
                    self.end_headers()
                    return
                self.send_response(206 if start else 200)
                unknown = self.path in outer.no_length
                if start:
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{'*' if unknown else len(data)}")
                if unknown:
                    self.close_connection = True
                else:
                    self.send_header("Content-Length", str(len(data) - start))
                self.end_headers()
                body = data[start:]
                if self.path in outer.cut or self.path in outer.cut_at:
                    outer.cut.discard(self.path)
                    n = outer.cut_at.pop(self.path, len(body) // 2)
                    self.wfile.write(body[:n])
                    self.wfile.flush()
                    self.close_connection = True
                    return
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)

    def url(self, path):
        return f"http://127.0.0.1:{self.httpd.server_address[1]}{path}"


@pytest.fixture
def server():
    s = Server()
    s.thread.start()
    yield s
    s.httpd.shutdown()
    s.httpd.server_close()


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def repoimu_zip(tmp_path) -> bytes:
    """A GitHub-style archive (top folder RepoIMU-<commit>/) of a RepoIMU fixture."""
    src = tmp_path / "src"
    layouts.write_repoimu_tstick(src, "TStick_Test09_Trial2", layouts.motion(100.0, 8.0, seed=2),
                                 layouts.rotation((1, 0, 0), 2.0))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("RepoIMU-e810189/", "")
        zf.writestr("RepoIMU-e810189/README.md", "# RepoIMU\n")
        for p in sorted(src.rglob("*.csv")):
            zf.write(p, "RepoIMU-e810189/" + p.relative_to(src).as_posix())
    return buf.getvalue()


def test_fetch_downloads_verifies_and_extracts(tmp_path, server):
    data = repoimu_zip(tmp_path)
    server.files["/repo.zip"] = data
    root = tmp_path / "root"
    res = fetch_dataset("repoimu", root, [Download(server.url("/repo.zip"), sha(data), strip=1)], progress=False)
    assert res.files[0][2] == sha(data) and res.extracted == 2
    assert (root / "repoimu" / "TStick" / "TStick_Test09_Trial2.csv").is_file()
    assert get_dataset("repoimu", root).load_trial("TStick_Test09_Trial2").n == 800
    # already there with the right hash: not downloaded again
    n = len(server.requests)
    fetch_dataset("repoimu", root, [Download(server.url("/repo.zip"), sha(data), strip=1)], progress=False)
    assert len(server.requests) == n


def test_fetch_cli_with_progress_and_printed_sha256(tmp_path, server):
    data = repoimu_zip(tmp_path)
    server.files["/repo.zip"] = data
    res = CliRunner().invoke(main, ["datasets", "fetch", "repoimu", "--data-root", str(tmp_path / "r"),
                                    "--url", server.url("/repo.zip"), "--sha256", sha(data), "--strip", "1"])
    assert res.exit_code == 0, res.output
    assert sha(data) in res.output and "2 files" in res.output
    assert (tmp_path / "r" / "repoimu" / "README.md").is_file()


def test_interrupted_download_resumes_with_range(tmp_path, server):
    data = np.random.default_rng(0).bytes(300_000)
    server.files["/big.bin"] = data
    server.cut.add("/big.bin")
    path, got = download(server.url("/big.bin"), tmp_path / "big.bin", sha(data), progress=False)
    assert got == sha(data) and path.read_bytes() == data and not (tmp_path / "big.bin.part").exists()
    ranges = [r for p, r in server.requests if p == "/big.bin"]
    assert ranges[0] is None and ranges[1] == f"bytes={len(data) // 2}-"


def test_server_ignoring_range_restarts_from_zero(tmp_path, server):
    data = np.random.default_rng(1).bytes(200_000)
    server.files["/f.bin"] = data
    server.cut.add("/f.bin")
    server.ignore_range = True
    path, got = download(server.url("/f.bin"), tmp_path / "f.bin", sha(data), progress=False)
    assert path.read_bytes() == data and got == sha(data)


def test_corrupted_download_is_rejected_deleted_and_not_extracted(tmp_path, server):
    data = repoimu_zip(tmp_path)
    good = sha(data)
    server.files["/repo.zip"] = data[:-100] + bytes(100)      # damaged in transit
    root = tmp_path / "root"
    with pytest.raises(ChecksumError, match=r"sha256 mismatch: downloaded [0-9a-f]{64}, expected " + good):
        fetch_dataset("repoimu", root, [Download(server.url("/repo.zip"), good, strip=1)], progress=False)
    assert not (root / "repoimu").exists()
    assert not list((root / ".downloads").iterdir())
    res = CliRunner().invoke(main, ["datasets", "fetch", "repoimu", "--data-root", str(root),
                                    "--url", server.url("/repo.zip"), "--sha256", good, "--no-progress"])
    assert res.exit_code == 1 and "sha256 mismatch" in res.output


def test_http_error_and_dataset_without_download(tmp_path, server):
    with pytest.raises(FetchError, match=r"HTTP 404"):
        download(server.url("/missing.zip"), tmp_path / "m.zip", progress=False)
    with pytest.raises(FetchUnavailableError, match=r"no direct download: .*deepio.cs.ox.ac.uk"):
        fetch_dataset("oxiod", tmp_path, progress=False)
    res = CliRunner().invoke(main, ["datasets", "fetch", "oxiod", "--data-root", str(tmp_path)])
    assert res.exit_code == 1 and "deepio" in res.output


# -- malicious archives --------------------------------------------------------------------------------------------
def zip_bytes(entries) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for e in entries:
            if isinstance(e, zipfile.ZipInfo):
                zf.writestr(e, "target.txt")
            else:
                name, data, method = e
                zf.writestr(zipfile.ZipInfo(name), data, compress_type=method)
    return buf.getvalue()


def tar_bytes(members) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tf:
        for ti, data in members:
            tf.addfile(ti, io.BytesIO(data) if data is not None else None)
    return buf.getvalue()


def tinfo(name, kind=tarfile.REGTYPE, size=0, link=""):
    ti = tarfile.TarInfo(name)
    ti.type, ti.size, ti.linkname = kind, size, link
    return ti


def zip_symlink():
    zi = zipfile.ZipInfo("data/link")
    zi.external_attr = (stat.S_IFLNK | 0o777) << 16
    return zi


OK = ("ok.txt", b"fine", zipfile.ZIP_DEFLATED)
MALICIOUS = {
    "zip-parent-escape": (lambda: zip_bytes([OK, ("data/../../evil.txt", b"x", zipfile.ZIP_DEFLATED)]),
                          r"'\.\.' escapes"),
    "zip-absolute": (lambda: zip_bytes([OK, ("/tmp/evil.txt", b"x", zipfile.ZIP_DEFLATED)]), r"absolute path"),
    "zip-symlink": (lambda: zip_bytes([OK, zip_symlink()]), r"is a symlink"),
    "zip-bomb": (lambda: zip_bytes([OK, ("zeros.bin", bytes(30 * 2**20), zipfile.ZIP_BZIP2)]), r"expands \d+:1"),
    "tar-symlink": (lambda: tar_bytes([(tinfo("ok.txt", size=4), b"fine"),
                                       (tinfo("l", tarfile.SYMTYPE, link="/etc/passwd"), None)]),
                    r"is a symlink"),
    "tar-hardlink": (lambda: tar_bytes([(tinfo("ok.txt", size=4), b"fine"),
                                        (tinfo("h", tarfile.LNKTYPE, link="ok.txt"), None)]),
                     r"is a hard link"),
    "tar-device": (lambda: tar_bytes([(tinfo("ok.txt", size=4), b"fine"), (tinfo("dev", tarfile.CHRTYPE), None)]),
                   r"is a device file"),
    "tar-escape": (lambda: tar_bytes([(tinfo("ok.txt", size=4), b"fine"), (tinfo("../../evil.txt", size=1), b"x")]),
                   r"'\.\.' escapes"),
}


@pytest.mark.parametrize("case", sorted(MALICIOUS))
def test_malicious_archive_is_refused_before_anything_is_written(tmp_path, case):
    make, pattern = MALICIOUS[case]
    archive = tmp_path / ("a.zip" if case.startswith("zip") else "a.tar.gz")
    archive.write_bytes(make())
    target = tmp_path / "deep" / "target"
    with pytest.raises(UnsafeArchiveError, match=pattern):
        extract_archive(archive, target)
    assert not any(target.iterdir())                              # not even the harmless member
    assert not list(tmp_path.rglob("evil.txt"))


def test_absurd_total_size_and_member_count_are_refused(tmp_path):
    archive = tmp_path / "a.zip"
    archive.write_bytes(zip_bytes([("a.bin", bytes(1000), zipfile.ZIP_STORED),
                                   ("b.bin", bytes(1000), zipfile.ZIP_STORED)]))
    with pytest.raises(UnsafeArchiveError, match=r"unpacks to more than 1500 bytes"):
        extract_archive(archive, tmp_path / "t", max_total_bytes=1500)
    with pytest.raises(UnsafeArchiveError, match=r"2 members \(limit 1\)"):
        extract_archive(archive, tmp_path / "t", max_members=1)
    assert len(extract_archive(archive, tmp_path / "t")) == 2


def test_malicious_archive_through_fetch(tmp_path, server):
    data = MALICIOUS["zip-parent-escape"][0]()
    server.files["/evil.zip"] = data
    with pytest.raises(UnsafeArchiveError):
        fetch_dataset("repoimu", tmp_path / "root", [Download(server.url("/evil.zip"), sha(data))], progress=False)
    assert not list(tmp_path.rglob("evil.txt"))


# -- Sassari: the authors' release v5 as a GitHub commit archive, checked by git blob ids ---------------------------
SASSARI_COMMIT = "a2011241c7be334d04b4c6a53011f46d9f91b7df"
SASSARI_BLOBS = {"fast_v4.mat": "60c2be46232f86d3c67b4c9f01cb5c30b754e7b2",
                 "medium_v4.mat": "7ddf6c4a306092a7ea1c127b02e4e4c1c43a73e2",
                 "slow_v4.mat": "fa8b21b26ceab9e2a7ad0ae706a1eb1127395358"}
SASSARI_ARCHIVE = f"/marcocaruso/mimu_optical_dataset_caruso_sassari/archive/{SASSARI_COMMIT}.zip"


def git_blob(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def sassari_zip(tmp_path, stems=("fast_v4", "medium_v4", "slow_v4")) -> tuple[bytes, dict[str, str]]:
    """A GitHub-style archive of the release (top folder <repo>-<commit>/, the .mat files at its
    top level next to LICENSE.txt, README.md and the set-up picture) and the files' blob ids."""
    src = tmp_path / "sassari-src"
    for i, stem in enumerate(stems):
        layouts.write_sassari(src, stem, layouts.motion(100.0, 8.0, seed=30 + i))
    top = f"mimu_optical_dataset_caruso_sassari-{SASSARI_COMMIT}/"
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(top, "")
        zf.writestr(top + "LICENSE.txt", "MIT License\n\nCopyright (c) 2021 Marco Caruso\n")
        zf.writestr(top + "README.md", "# mimu_optical_dataset_caruso_sassari\n")
        zf.writestr(top + "1619619646-3053265616.png", b"\x89PNG\r\n")
        for p in sorted(src.glob("*.mat")):
            zf.write(p, top + p.name)
    return buf.getvalue(), {p.name: git_blob(p.read_bytes()) for p in src.glob("*.mat")}


def local_catalogue(tmp_path, monkeypatch, url: str, blobs: dict[str, str]):
    """The shipped datasets.toml with Sassari's archive URL and blob ids replaced (a mirror)."""
    from imubench.datasets.config import config_path
    text = config_path().read_text(encoding="utf-8")
    text = text.replace(f"https://github.com{SASSARI_ARCHIVE}", url)
    for name, blob in blobs.items():
        text = text.replace(SASSARI_BLOBS[name], blob)
    path = tmp_path / "datasets.toml"
    path.write_text(text, encoding="utf-8")
    monkeypatch.setenv("IMUBENCH_DATASETS_TOML", str(path))


def test_git_blob_id_is_gits():
    import tempfile
    from pathlib import Path

    from imubench.datasets.readers import git_blob_sha1
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "f"
        p.write_bytes(b"hello\n")
        assert git_blob_sha1(p) == "ce013625030ba8dba906f756967f9e9ca394464a"     # `git hash-object`
        p.write_bytes(b"")
        assert git_blob_sha1(p) == "e69de29bb2d1d6434b8b29ae775ad8c2e48c5391"


def test_sassari_catalogue_entry_is_the_authors_release():
    from imubench.datasets.config import dataset_entry
    e = dataset_entry("sassari")
    assert [d["url"] for d in e["downloads"]] == [f"https://github.com{SASSARI_ARCHIVE}"]
    assert e["downloads"][0]["strip"] == 1 and e["git_blobs"] == SASSARI_BLOBS
    assert e["licence"].startswith("MIT") and "LICENSE.txt" in e["licence"]
    assert "Heuristic Approach for Suboptimal Parameters Tuning" in e["citation"]
    assert "IEEE Sensors Journal 21(3):3408-3419, 2021" in e["citation"]
    assert "doi:10.1109/JSEN.2020.3024806" in e["citation"]
    assert "v5" in e["source"] and SASSARI_COMMIT in e["source"] and "_v4.mat" in e["source"] + e["layout"]
    assert "manual" not in e


def test_sassari_fetch_info_verify_as_a_user_types_them(tmp_path, server, monkeypatch):
    data, blobs = sassari_zip(tmp_path)
    server.files[SASSARI_ARCHIVE] = data
    local_catalogue(tmp_path, monkeypatch, server.url(SASSARI_ARCHIVE), blobs)
    root = tmp_path / "data"
    res = CliRunner().invoke(main, ["datasets", "fetch", "sassari", "--data-root", str(root)])
    assert res.exit_code == 0, res.output
    out = " ".join(res.output.split())
    for name, blob in blobs.items():
        assert f"ok {name}: git blob {blob} (the published file)" in out
        assert (root / "sassari" / name).is_file()
    assert "6 files" in out and (root / "sassari" / "LICENSE.txt").is_file()
    res = CliRunner().invoke(main, ["datasets", "info", "sassari", "--data-root", str(root)], env={"COLUMNS": "250"})
    assert res.exit_code == 0, res.output
    out = " ".join(res.output.split())
    assert "Caruso, A. M. Sabatini, M. Knaflitz, M. Gazzoni, U. Della Croce, A. Cereatti" in out
    assert "doi:10.1109/JSEN.2020.3024806" in out and "licence: MIT" in out
    assert f"source: release v5 of the authors' repository (tag v5 = commit {SASSARI_COMMIT})" in out
    assert f"file: fast_v4.mat (git blob {blobs['fast_v4.mat']})" in out
    assert "train (9)" in out and "test (9)" in out and "fast_v4_AP1" in out and "slow_v4_XS2" in out
    res = CliRunner().invoke(main, ["datasets", "verify", "sassari", "--data-root", str(root), "-t", "fast_v4_*"])
    assert res.exit_code == 0 and "6 trials loaded" in res.output, res.output
    mat = root / "sassari" / "fast_v4.mat"                          # a modified copy (its text header): verify names it
    mat.write_bytes(mat.read_bytes().replace(b"MATLAB 5.0 MAT-file", b"MATLAB 5.0 MAT-FILE", 1))
    res = CliRunner().invoke(main, ["datasets", "verify", "sassari", "--data-root", str(root), "-t", "fast_v4_AP1"],
                             env={"COLUMNS": "250"})
    assert res.exit_code == 1 and "fast_v4.mat: git blob" in res.output, res.output


def test_sassari_fetch_rejects_files_that_are_not_the_published_ones(tmp_path, server):
    data, _ = sassari_zip(tmp_path)                    # fixture files: not the authors' blobs
    server.files["/v5.zip"] = data
    root = tmp_path / "root"
    with pytest.raises(ChecksumError, match=r"fast_v4\.mat: git blob [0-9a-f]{40}, expected "
                                            + SASSARI_BLOBS["fast_v4.mat"]):
        fetch_dataset("sassari", root, [Download(server.url("/v5.zip"), strip=1)], progress=False)
    assert not list((root / "sassari").glob("*.mat")) and not list((root / ".downloads").iterdir())
    assert (root / "sassari" / "LICENSE.txt").is_file()
    res = CliRunner().invoke(main, ["datasets", "fetch", "sassari", "--data-root", str(root), "--no-progress",
                                    "--url", server.url("/v5.zip"), "--strip", "1"])
    assert res.exit_code == 1 and "not the published file" in res.output


def test_sassari_fetch_names_a_missing_file(tmp_path, server, monkeypatch):
    data, blobs = sassari_zip(tmp_path, stems=("fast_v4", "medium_v4"))
    server.files[SASSARI_ARCHIVE] = data
    local_catalogue(tmp_path, monkeypatch, server.url(SASSARI_ARCHIVE), {**blobs, "slow_v4.mat": "0" * 40})
    with pytest.raises(FetchError, match=r"does not contain slow_v4\.mat .*found: 1619619646-3053265616\.png, "
                                         r"LICENSE\.txt, README\.md, fast_v4\.mat, medium_v4\.mat"):
        fetch_dataset("sassari", tmp_path / "root", progress=False)


# -- size and ratio budget for every format and member (issue 14 §5) ------------------------------------------
class Zeros(io.RawIOBase):
    """``n`` zero bytes, produced as read (a bomb's payload without holding it in memory)."""

    def __init__(self, n):
        self.left = n

    def readable(self):
        return True

    def readinto(self, b):
        k = min(len(b), self.left)
        b[:k] = bytes(k)
        self.left -= k
        return k


def tar_of(members, mode="w") -> bytes:
    """A tar (``mode`` "w", "w:gz", "w:bz2", "w:xz") of ``members`` [(name, bytes or int zeros)]."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode=mode) as tf:
        for name, data in members:
            size = data if isinstance(data, int) else len(data)
            tf.addfile(tinfo(name, size=size), Zeros(data) if isinstance(data, int) else io.BytesIO(data))
    return buf.getvalue()


TAR_MODES = {"tar": "w", "tar.gz": "w:gz", "tar.bz2": "w:bz2", "tar.xz": "w:xz"}


@pytest.mark.parametrize("fmt", sorted(TAR_MODES))
def test_tar_bomb_is_refused_in_every_compression_before_anything_is_written(tmp_path, fmt):
    """tar had no ratio check: 850 B of tar.bz2 unpacked to 1 GiB. Here 64 MiB of zeros."""
    data = tar_of([("ok.txt", b"fine"), ("zeros.bin", (2 if fmt == "tar" else 64) << 20)], TAR_MODES[fmt])
    archive = tmp_path / f"bomb.{fmt}"
    archive.write_bytes(data)
    # plain tar and gzip cannot exceed ~1030:1; their budget is held with tighter limits
    limits = {"tar": {"max_total_bytes": 1 << 20}, "tar.gz": {"max_ratio": 500.0}}.get(fmt, {})
    pattern = r"unpacks to more than" if fmt == "tar" else r"over \d+:1 \(limit\): a decompression bomb"
    with pytest.raises(UnsafeArchiveError, match=pattern):
        extract_archive(archive, tmp_path / "t", **limits)
    assert not any((tmp_path / "t").iterdir())
    with pytest.raises(UnsafeArchiveError, match=pattern):
        check_archive(archive, **limits)
    assert len(data) < (3 << 20 if fmt == "tar" else 200_000)


def test_zip_of_many_small_bomb_members_is_refused(tmp_path):
    """zip members of 1 MiB or less skipped the ratio check: 87 KB unpacked to 600 MiB."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_BZIP2) as zf:
        for k in range(40):
            zf.writestr(f"part{k:02d}.bin", bytes(512 << 10))
    archive = tmp_path / "small.zip"
    archive.write_bytes(buf.getvalue())
    assert archive.stat().st_size < 20_000
    with pytest.raises(UnsafeArchiveError, match=r"expands \d+:1|over 1000:1"):
        extract_archive(archive, tmp_path / "t")
    assert not any((tmp_path / "t").iterdir())


def test_honest_archives_of_every_format_extract(tmp_path):
    rng = np.random.default_rng(3)
    files = [("d/a.bin", rng.bytes(70_000)), ("d/b.txt", b"x" * 100_000), ("c.csv", b"1;2;3\n" * 5000)]
    for fmt, mode in TAR_MODES.items():
        archive = tmp_path / f"ok.{fmt}"
        archive.write_bytes(tar_of(files, mode))
        out = extract_archive(archive, tmp_path / fmt)
        assert sorted(p.relative_to(tmp_path / fmt).as_posix() for p in out) == sorted(n for n, _ in files)
        assert (tmp_path / fmt / "d" / "a.bin").read_bytes() == files[0][1]
    archive = tmp_path / "ok.zip"
    archive.write_bytes(zip_bytes([(n, d, zipfile.ZIP_DEFLATED) for n, d in files]))
    assert len(extract_archive(archive, tmp_path / "zip")) == 3


# -- incomplete downloads (issue 14 §5) ------------------------------------------------------------------------
THREE = [("repo/a.txt", b"a" * 3000), ("repo/b.txt", b"b" * 3000), ("repo/c.txt", b"c" * 3000)]


def test_tar_cut_at_a_member_boundary_is_not_extracted(tmp_path):
    data = tar_of(THREE)
    cut = 2 * (512 + 3072)                              # header + data (padded to 512) of two members
    archive = tmp_path / "cut.tar"
    archive.write_bytes(data[:cut])
    with pytest.raises(FetchError, match=r"ends after member 'repo/b.txt' without its end-of-archive marker"):
        extract_archive(archive, tmp_path / "t")
    assert not list((tmp_path / "t").rglob("*.txt"))


def test_truncated_tar_gz_is_a_clear_error(tmp_path, server):
    data = tar_of([(n, np.random.default_rng(4).bytes(50_000)) for n, _ in THREE], "w:gz")
    archive = tmp_path / "cut.tar.gz"
    archive.write_bytes(data[: len(data) // 2])
    with pytest.raises(FetchError, match=r"truncated or corrupted"):
        extract_archive(archive, tmp_path / "t")
    server.files["/cut.tar.gz"] = data[: len(data) // 2]          # what the server has is cut: no resume helps
    server.no_length.add("/cut.tar.gz")
    root = tmp_path / "root"
    res = CliRunner().invoke(main, ["datasets", "fetch", "repoimu", "--data-root", str(root), "--no-progress",
                                    "--url", server.url("/cut.tar.gz")])
    out = " ".join(res.output.split())
    assert res.exit_code == 1 and "Aborted!" not in out, out
    assert "download incomplete: the archive is truncated or corrupted" in out and "kept in" in out
    assert (root / ".downloads" / "cut.tar.gz.part").is_file() and not (root / ".downloads" / "cut.tar.gz").exists()
    assert not (root / "repoimu").exists() or not list((root / "repoimu").rglob("*.txt"))


@pytest.mark.parametrize("fmt", ["tar", "tar.gz", "zip"])
def test_download_cut_without_content_length_is_kept_as_part_and_resumed(tmp_path, server, fmt):
    if fmt == "zip":
        data = zip_bytes([(n, d, zipfile.ZIP_DEFLATED) for n, d in THREE])
        cut = len(data) // 2
    else:
        data = tar_of(THREE, TAR_MODES[fmt])
        cut = 2 * (512 + 3072) if fmt == "tar" else len(data) // 2   # the tar at a member boundary
    path = f"/three.{fmt}"
    server.files[path] = data
    server.no_length.add(path)
    server.cut_at[path] = cut
    root = tmp_path / "root"
    dl = [Download(server.url(path), strip=1)]
    with pytest.raises(FetchError, match=r"download incomplete: .*kept in .*\.part .*run the command again to resume"):
        fetch_dataset("repoimu", root, dl, progress=False)
    part = root / ".downloads" / f"three.{fmt}.part"
    assert part.stat().st_size == cut and not (root / ".downloads" / f"three.{fmt}").exists()
    assert not (root / "repoimu").exists() or not list((root / "repoimu").rglob("*.txt"))
    res = fetch_dataset("repoimu", root, dl, progress=False)         # the next run resumes and completes
    assert res.extracted == 3 and (root / "repoimu" / "c.txt").read_bytes() == THREE[2][1]
    assert [r for p, r in server.requests if p == path][-1] == f"bytes={cut}-"
    assert (root / ".downloads" / f"three.{fmt}").read_bytes() == data and not part.exists()


def test_file_without_length_or_sha256_is_not_taken_as_complete(tmp_path, server):
    server.files["/blob.bin"] = b"x" * 5000
    server.no_length.add("/blob.bin")
    with pytest.raises(FetchError, match=r"cannot tell whether the download is complete .*kept in .*blob.bin.part"):
        download(server.url("/blob.bin"), tmp_path / "blob.bin", progress=False)
    path, got = download(server.url("/blob.bin"), tmp_path / "blob.bin", sha(b"x" * 5000), progress=False)
    assert path.read_bytes() == b"x" * 5000 and got == sha(b"x" * 5000)
