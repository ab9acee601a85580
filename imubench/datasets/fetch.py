"""``imubench datasets fetch``: download a dataset from its official source and unpack it safely.

- Downloads go to ``<data root>/.downloads/<file>.part`` with a progress bar and resume (HTTP
  ``Range``) after an interrupted transfer, are checked against the sha256 from ``datasets.toml``
  when one is given (a mismatch deletes the file and raises :class:`ChecksumError`), and are
  renamed to ``<file>`` when complete; the computed sha256 is returned so it can be pinned.
- Archives (zip, tar, tar.gz/bz2/xz) are checked completely before anything is written: members
  that are absolute, contain ``..`` or otherwise resolve outside the target folder, links
  (symbolic or hard), device files and FIFOs, more than ``max_members`` entries, a total size
  over ``max_total_bytes`` or a compression ratio over ``max_ratio`` raise
  :class:`UnsafeArchiveError`. Extraction streams each member and stops if it yields more bytes
  than it declared.
- Files listed in ``[datasets.NAME.git_blobs]`` (paths relative to the dataset folder) are checked
  after extraction against their **git blob id** (SHA-1 of ``b"blob <size>\\0" + content``: what
  a repository's commit names them by, so an archive GitHub builds on the fly can still be
  checked file by file). A missing or different file raises :class:`FetchError` /
  :class:`ChecksumError`; the archive and the bad files are deleted so that a rerun downloads anew.
"""
from __future__ import annotations

import hashlib
import http.client
import os
import shutil
import stat
import tarfile
import time
import urllib.error
import urllib.parse
import urllib.request
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, Callable

from .base import DataNotFoundError, get_dataset, resolve_data_root
from .config import dataset_entry
from .readers import check_git_blobs, git_blob_sha1, sha256_file

__all__ = ["Download", "FetchError", "ChecksumError", "UnsafeArchiveError", "FetchUnavailableError", "download",
           "extract_archive", "fetch_dataset"]

MAX_TOTAL_BYTES = 200 * 2**30     # no dataset of the paper comes near 200 GiB unpacked
MAX_MEMBERS = 500_000
MAX_RATIO = 1000.0                # deflate tops out near 1030:1; beyond that is a bomb
CHUNK = 1 << 16


class FetchError(ValueError):
    """A download or extraction failed; the message says what to do."""


class ChecksumError(FetchError):
    """The downloaded file's sha256 is not the published one."""


class UnsafeArchiveError(FetchError):
    """An archive member would escape the target folder, is a link, or is absurdly large."""


class FetchUnavailableError(FetchError):
    """The dataset has no direct download (registration or a manual step is needed)."""


@dataclass(frozen=True)
class Download:
    """One file to fetch: ``url``; ``sha256`` ("" when not pinned); ``strip`` leading path
    components to drop when extracting; ``dest`` sub-folder of the dataset folder to extract into;
    ``extract`` False to keep the file as downloaded."""

    url: str
    sha256: str = ""
    strip: int = 0
    dest: str = ""
    extract: bool = True

    @classmethod
    def from_entry(cls, e: dict[str, Any]) -> "Download":
        unknown = set(e) - {"url", "sha256", "strip", "dest", "extract"}
        if unknown or "url" not in e:
            raise ValueError(f"datasets.toml download entry {e!r}: needs 'url'; unknown keys {sorted(unknown)}")
        return cls(url=e["url"], sha256=e.get("sha256", "").lower(), strip=int(e.get("strip", 0)),
                   dest=e.get("dest", ""), extract=bool(e.get("extract", True)))

    @property
    def filename(self) -> str:
        name = PurePosixPath(urllib.parse.urlparse(self.url).path).name
        return name or hashlib.sha256(self.url.encode()).hexdigest()[:16]


# -- download -------------------------------------------------------------------------------------
def _progress(enabled: bool):
    from rich.progress import (BarColumn, DownloadColumn, Progress, TextColumn, TimeRemainingColumn,
                               TransferSpeedColumn)
    return Progress(TextColumn("{task.description}"), BarColumn(), DownloadColumn(), TransferSpeedColumn(),
                    TimeRemainingColumn(), disable=not enabled, transient=False)


def download(url: str, dest: Path, sha256: str = "", *, progress: bool = True, timeout: float = 60.0,
             retries: int = 3, opener: Callable[..., Any] | None = None) -> tuple[Path, str]:
    """Download ``url`` to ``dest`` (resuming ``dest.part``); returns ``(dest, sha256 hex)``.

    An existing ``dest`` whose sha256 matches (or any existing ``dest`` when none is pinned) is
    kept. An interrupted transfer is resumed with an HTTP Range request, up to ``retries`` times;
    a server that ignores the Range restarts from zero.
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    if dest.is_file():
        got = sha256_file(dest)
        if not sha256 or got == sha256:
            return dest, got
        dest.unlink()
    part = dest.with_name(dest.name + ".part")
    opener = opener or urllib.request.urlopen
    attempt = 0
    with _progress(progress) as bar:
        task = bar.add_task(dest.name, total=None)
        while True:
            offset = part.stat().st_size if part.exists() else 0
            headers = {"User-Agent": "imubench-fetch/1"}
            if offset:
                headers["Range"] = f"bytes={offset}-"
            try:
                with opener(urllib.request.Request(url, headers=headers), timeout=timeout) as resp:
                    status = getattr(resp, "status", 200)
                    if offset and status != 206:
                        offset = 0  # the server ignored the Range: start again
                    if offset and not str(resp.headers.get("Content-Range", "")).startswith(f"bytes {offset}-"):
                        raise FetchError(f"{url}: server answered Range {offset}- with "
                                         f"{resp.headers.get('Content-Range')!r}")
                    length = resp.headers.get("Content-Length")
                    total = offset + int(length) if length and length.isdigit() else None
                    bar.update(task, total=total, completed=offset)
                    with open(part, "ab" if offset else "wb") as out:
                        got = offset
                        for chunk in iter(lambda: resp.read(CHUNK), b""):
                            out.write(chunk)
                            got += len(chunk)
                            bar.update(task, completed=got)
                    if total is not None and got < total:
                        raise ConnectionError(f"connection closed after {got} of {total} bytes")
                break
            except urllib.error.HTTPError as exc:
                if exc.code == 416 and offset:  # Range not satisfiable: the part is stale
                    part.unlink()
                    continue
                raise FetchError(f"{url}: HTTP {exc.code} {exc.reason}") from None
            except (ConnectionError, TimeoutError, OSError, http.client.HTTPException) as exc:
                attempt += 1
                if attempt > retries:
                    have = part.stat().st_size if part.exists() else 0
                    raise FetchError(f"{url}: download interrupted ({exc}); {have} bytes kept in {part}, "
                                     "run the command again to resume") from None
                time.sleep(min(2.0 ** attempt * 0.1, 5.0))
    got_sha = sha256_file(part)
    if sha256 and got_sha != sha256:
        part.unlink()
        raise ChecksumError(f"{url}: sha256 mismatch: downloaded {got_sha}, expected {sha256}; "
                            "the corrupted download was deleted, run the command again")
    os.replace(part, dest)
    return dest, got_sha


# -- extraction -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Member:
    name: str
    kind: str          # "file", "dir" or a rejected kind
    size: int
    packed: int | None
    handle: Any


def _members(archive: Path) -> tuple[str, list[_Member]]:
    if zipfile.is_zipfile(archive):
        zf = zipfile.ZipFile(archive)
        out = []
        for info in zf.infolist():
            mode = info.external_attr >> 16
            if stat.S_ISLNK(mode):
                kind = "symlink"
            elif info.is_dir():
                kind = "dir"
            elif mode and not stat.S_ISREG(mode) and stat.S_IFMT(mode):
                kind = "special file"
            else:
                kind = "file"
            out.append(_Member(info.filename, kind, info.file_size, info.compress_size, info))
        return "zip", out
    try:
        tf = tarfile.open(archive, "r:*")
    except (tarfile.TarError, OSError) as exc:
        raise FetchError(f"{archive}: not a zip or tar archive ({exc})") from None
    out = []
    for ti in tf.getmembers():
        kind = ("file" if ti.isreg() else "dir" if ti.isdir() else "symlink" if ti.issym() else
                "hard link" if ti.islnk() else "device file" if (ti.ischr() or ti.isblk()) else
                "fifo" if ti.isfifo() else "special file")
        out.append(_Member(ti.name, kind, ti.size, None, ti))
    return "tar", out


def _target_path(target: Path, name: str, strip: int) -> Path | None:
    if "\x00" in name:
        raise UnsafeArchiveError(f"member {name!r}: NUL byte in name")
    norm = name.replace("\\", "/")
    if norm.startswith("/") or (len(norm) > 1 and norm[1] == ":"):
        raise UnsafeArchiveError(f"member {name!r}: absolute path")
    parts = [p for p in norm.split("/") if p not in ("", ".")]
    if ".." in parts:
        raise UnsafeArchiveError(f"member {name!r}: '..' escapes the target folder")
    parts = parts[strip:]
    if not parts:
        return None
    path = (target / Path(*parts)).resolve()
    root = target.resolve()
    if os.path.commonpath([root, path]) != str(root):
        raise UnsafeArchiveError(f"member {name!r}: resolves outside {target}")
    return path


def extract_archive(archive: Path, target: Path, *, strip: int = 0, max_total_bytes: int = MAX_TOTAL_BYTES,
                    max_members: int = MAX_MEMBERS, max_ratio: float = MAX_RATIO) -> list[Path]:
    """Extract ``archive`` into ``target`` after checking every member; returns the files written."""
    kind, members = _members(Path(archive))
    if len(members) > max_members:
        raise UnsafeArchiveError(f"{archive}: {len(members)} members (limit {max_members})")
    plan: list[tuple[_Member, Path]] = []
    total = 0
    target = Path(target)
    target.mkdir(parents=True, exist_ok=True)
    for m in members:
        if m.kind not in ("file", "dir"):
            raise UnsafeArchiveError(f"{archive}: member {m.name!r} is a {m.kind}; links and special files "
                                     "are refused")
        path = _target_path(target, m.name, strip)
        if path is None:
            continue
        if m.kind == "file":
            total += m.size
            if m.packed is not None and m.size > (1 << 20) and m.size > max_ratio * max(m.packed, 1):
                raise UnsafeArchiveError(f"{archive}: member {m.name!r} expands {m.size / max(m.packed, 1):.0f}:1 "
                                         f"(limit {max_ratio:.0f}:1): a decompression bomb?")
        if total > max_total_bytes:
            raise UnsafeArchiveError(f"{archive}: unpacks to more than {max_total_bytes} bytes (limit); refused")
        plan.append((m, path))
    written: list[Path] = []
    opened = zipfile.ZipFile(archive) if kind == "zip" else tarfile.open(archive, "r:*")
    with opened:
        for m, path in plan:
            if m.kind == "dir":
                path.mkdir(parents=True, exist_ok=True)
                continue
            path.parent.mkdir(parents=True, exist_ok=True)
            src = opened.open(m.handle) if kind == "zip" else opened.extractfile(m.handle)
            if src is None:
                raise UnsafeArchiveError(f"{archive}: member {m.name!r} has no data")
            tmp = path.with_name(path.name + ".imubench-tmp")
            n = 0
            try:
                with src, open(tmp, "wb") as out:
                    for chunk in iter(lambda: src.read(CHUNK), b""):
                        n += len(chunk)
                        if n > m.size:
                            raise UnsafeArchiveError(f"{archive}: member {m.name!r} yields more than its declared "
                                                     f"{m.size} bytes")
                        out.write(chunk)
                os.replace(tmp, path)
            finally:
                if tmp.exists():
                    tmp.unlink()
            written.append(path)
    return written


# -- the dataset-level command -----------------------------------------------------------------------
@dataclass
class FetchResult:
    dataset: str
    target: Path
    files: list[tuple[str, Path, str]]   # (url, downloaded file, sha256)
    extracted: int
    blobs: list[tuple[str, str]]         # (file relative to target, git blob id): checked and equal


def configured_downloads(name: str) -> list[Download]:
    return [Download.from_entry(e) for e in dataset_entry(name).get("downloads", [])]


def fetch_dataset(name: str, data_root: str | os.PathLike | None = None, downloads: list[Download] | None = None,
                  *, progress: bool = True, keep_archives: bool = True, **limits: Any) -> FetchResult:
    """Download and unpack dataset ``name`` into ``<data root>/<its path>``, then check the files
    of ``[datasets.NAME.git_blobs]``.

    ``downloads`` overrides the ``datasets.toml`` entries (tests and mirrors). Without any,
    :class:`FetchUnavailableError` carries the manual instructions from ``datasets.toml``.
    """
    cls = get_dataset(name, data_root)  # the adapter; its name is the catalogue entry's
    downloads = list(downloads) if downloads else configured_downloads(cls.name)
    if not downloads:
        manual = dataset_entry(cls.name).get("manual") or "see docs/datasets.md"
        raise FetchUnavailableError(f"dataset '{cls.name}' has no direct download: {manual}")
    root = resolve_data_root(data_root)
    if root is None:
        raise DataNotFoundError(f"fetch {cls.name}: no data root; pass --data-root DIR or set $IMUBENCH_DATA")
    target = cls.path
    cache = root / ".downloads"
    files = []
    extracted = 0
    for d in downloads:
        path, sha = download(d.url, cache / d.filename, d.sha256, progress=progress)
        files.append((d.url, path, sha))
        if d.extract:
            extracted += len(extract_archive(path, target / d.dest if d.dest else target, strip=d.strip, **limits))
        else:
            (target / d.dest).mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target / d.dest / d.filename)
            extracted += 1
        if d.extract and not keep_archives:
            path.unlink()
    blobs = dataset_entry(cls.name).get("git_blobs", {})
    checked = check_git_blobs(target, blobs)
    missing = [rel for rel, _, got in checked if got is None]
    wrong = [(rel, want, got) for rel, want, got in checked if got is not None and got != want]
    if missing or wrong:
        for _, p, _ in files:                       # the cached download is what went wrong
            p.unlink(missing_ok=True)
        for rel, _, _ in wrong:
            (target / rel).unlink()
    if missing:
        have = sorted(p.relative_to(target).as_posix() for p in target.rglob("*") if p.is_file())[:20]
        raise FetchError(f"{cls.name}: the download does not contain {', '.join(missing)} (expected in {target}; "
                         f"found: {', '.join(have) or 'nothing'}); the download was deleted")
    if wrong:
        found = "; ".join(f"{rel}: git blob {got}, expected {want}" for rel, want, got in wrong)
        raise ChecksumError(f"{cls.name}: {found} (not the published file); it and the download were deleted, "
                            "run the command again")
    return FetchResult(cls.name, target, files, extracted, [(rel, want) for rel, want, _ in checked])

