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
import published_layouts as L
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
    download,
    extract_archive,
    fetch_dataset,
)


class Server:
    """Serves ``files`` ({path: bytes}) with HTTP Range support; ``cut`` paths lose the connection
    halfway through their first response; ``ignore_range`` answers Range requests with 200."""

    def __init__(self):
        self.files, self.cut, self.requests = {}, set(), []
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
                if start:
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
                self.send_header("Content-Length", str(len(data) - start))
                self.end_headers()
                body = data[start:]
                if self.path in outer.cut:
                    outer.cut.discard(self.path)
                    self.wfile.write(body[: len(body) // 2])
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
    L.write_repoimu_tstick(src, "TStick_Test09_Trial2", L.motion(100.0, 8.0, seed=2), L.rotation((1, 0, 0), 2.0))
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
