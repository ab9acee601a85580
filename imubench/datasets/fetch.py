"""``imubench datasets fetch``: download a dataset from its official source and unpack it safely.

- Downloads go to ``<data root>/.downloads/<file>.part`` with a progress bar and resume (HTTP
  ``Range``) after an interrupted transfer, and are renamed to ``<file>`` only when known to be
  complete: the sha256 from ``datasets.toml`` matches (a mismatch deletes the file and raises
  :class:`ChecksumError`), else the length the server announced, else (an archive served without
  a length, as GitHub's are) the archive reads to its end. Otherwise the ``.part`` stays for the
  next run to resume and :class:`FetchError` says so. The computed sha256 is returned so it can
  be pinned.
- Archives (zip, tar, tar.gz/bz2/xz) are checked completely before anything is written: members
  that are absolute, contain ``..`` or otherwise resolve outside the target folder, links
  (symbolic or hard), device files and FIFOs, more than ``max_members`` entries, a total size
  over ``max_total_bytes``, or more unpacked bytes than ``max_ratio`` × the archive's size (in
  all, and per zip member) raise :class:`UnsafeArchiveError`; a tar is read to its end (its
  end-of-archive marker and the compressed stream's end included), so a truncated one raises
  :class:`FetchError`. Extraction streams each member under the same budget, stops if a member
  yields more bytes than it declared, and deletes what it wrote if it fails part-way.
- Files listed in ``[datasets.NAME.git_blobs]`` (paths relative to the dataset folder) are checked
  after extraction against their **git blob id** (SHA-1 of ``b"blob <size>\\0" + content``: what
  a repository's commit names them by, so an archive GitHub builds on the fly can still be
  checked file by file). A missing or different file raises :class:`FetchError` /
  :class:`ChecksumError`; the archive and the bad files are deleted so that a rerun downloads anew.
"""
from __future__ import annotations

import hashlib
import http.client
import lzma
import os
import shutil
import stat
import tarfile
import time
import urllib.error
import urllib.parse
import urllib.request
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from .base import DataNotFoundError, get_dataset, resolve_data_root
from .config import dataset_entry
from .readers import check_git_blobs, sha256_file

__all__ = ["Download", "FetchError", "ChecksumError", "UnsafeArchiveError", "FetchUnavailableError", "download",
           "check_archive", "extract_archive", "fetch_dataset"]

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
    def from_entry(cls, e: dict[str, Any]) -> Download:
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
    from rich.progress import BarColumn, DownloadColumn, Progress, TextColumn, TimeRemainingColumn, TransferSpeedColumn
    return Progress(TextColumn("{task.description}"), BarColumn(), DownloadColumn(), TransferSpeedColumn(),
                    TimeRemainingColumn(), disable=not enabled, transient=False)


def _content_total(resp: Any, offset: int) -> int | None:
    """The full size of the file a response is part of (bytes), when the server says it."""
    rng = str(resp.headers.get("Content-Range", ""))
    if offset and "/" in rng and rng.rsplit("/", 1)[1].isdigit():
        return int(rng.rsplit("/", 1)[1])
    length = resp.headers.get("Content-Length")
    return offset + int(length) if length and length.isdigit() else None


def download(url: str, dest: Path, sha256: str = "", *, progress: bool = True, timeout: float = 60.0,
             retries: int = 3, opener: Callable[..., Any] | None = None,
             check: Callable[[Path], Any] | None = None) -> tuple[Path, str]:
    """Download ``url`` to ``dest`` (resuming ``dest.part``); returns ``(dest, sha256 hex)``.

    An existing ``dest`` whose sha256 matches (or any existing ``dest`` when none is pinned) is
    kept: ``dest`` exists only for a download known to be complete. An interrupted transfer is
    resumed with an HTTP Range request, up to ``retries`` times; a server that ignores the Range
    restarts from zero. The transfer is complete when its sha256 matches the pinned one, else
    when its length matches the server's ``Content-Length`` (or ``Content-Range`` total), else
    when ``check(part)`` accepts it (an archive read to its end: :func:`check_archive`). Anything
    else keeps ``dest.part`` for the next run to resume and raises :class:`FetchError` saying so.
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
    total: int | None = None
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
                    total = _content_total(resp, offset)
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
    size = part.stat().st_size
    if sha256 and got_sha != sha256:
        part.unlink()
        raise ChecksumError(f"{url}: sha256 mismatch: downloaded {got_sha}, expected {sha256}; "
                            "the corrupted download was deleted, run the command again")
    if not sha256 and (total is None or size != total):
        if check is None:
            raise FetchError(f"{url}: cannot tell whether the download is complete (no sha256 pinned, the server sent "
                             f"no length); {size} bytes kept in {part}: pin its sha256 (--sha256) and run again")
        try:
            check(part)
        except UnsafeArchiveError:
            raise
        except FetchError as exc:
            raise FetchError(f"{url}: download incomplete: {exc}; {size} bytes kept in {part} (the server sent no "
                             "length), run the command again to resume") from None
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


#: members and archives smaller than this are never refused for their ratio (headers dominate)
RATIO_SLACK_BYTES = 1 << 16
#: tar's end-of-archive marker: two zero blocks of 512 bytes
TAR_END = bytes(1024)
#: what a truncated or corrupted compressed stream raises (gzip, bz2, lzma, zlib, zipfile, tarfile)
_STREAM_ERRORS = (EOFError, OSError, zlib.error, lzma.LZMAError, zipfile.BadZipFile, tarfile.TarError)


class _Budget:
    """Unpacked bytes of one archive against its limits: ``max_total_bytes`` in all, and
    ``max_ratio`` times the archive's size on disk (with :data:`RATIO_SLACK_BYTES` of slack)."""

    def __init__(self, archive: Path, max_total_bytes: int, max_ratio: float):
        self.archive, self.max_total, self.max_ratio = archive, max_total_bytes, max_ratio
        self.packed = max(Path(archive).stat().st_size, 1)
        self.total = 0

    def add(self, n: int, what: str) -> None:
        self.total += n
        if self.total > self.max_total:
            raise UnsafeArchiveError(f"{self.archive}: unpacks to more than {self.max_total} bytes (limit); refused "
                                     f"at {what}")
        if self.total > self.max_ratio * self.packed + RATIO_SLACK_BYTES:
            raise UnsafeArchiveError(f"{self.archive}: {self.packed} bytes unpack to more than {self.total} bytes, "
                                     f"over {self.max_ratio:.0f}:1 (limit): a decompression bomb? refused at {what}")


def _member_ratio(archive: Path, m: _Member, max_ratio: float) -> None:
    if m.packed is not None and m.size > RATIO_SLACK_BYTES and m.size > max_ratio * max(m.packed, 1):
        raise UnsafeArchiveError(f"{archive}: member {m.name!r} expands {m.size / max(m.packed, 1):.0f}:1 "
                                 f"(limit {max_ratio:.0f}:1): a decompression bomb?")


def _zip_members(zf: zipfile.ZipFile) -> list[_Member]:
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
    return out


def _tar_kind(ti: tarfile.TarInfo) -> str:
    return ("file" if ti.isreg() else "dir" if ti.isdir() else "symlink" if ti.issym() else
            "hard link" if ti.islnk() else "device file" if (ti.ischr() or ti.isblk()) else
            "fifo" if ti.isfifo() else "special file")


def _open(archive: Path) -> tuple[str, Any]:
    if zipfile.is_zipfile(archive):
        try:
            return "zip", zipfile.ZipFile(archive)
        except (zipfile.BadZipFile, OSError) as exc:
            raise FetchError(f"{archive}: corrupted zip archive ({exc})") from None
    with open(archive, "rb") as fh:
        head = fh.read(4)
    if head == b"PK\x03\x04":
        raise FetchError(f"{archive}: a zip archive without its central directory at the end (truncated?)")
    try:
        return "tar", tarfile.open(archive, "r:*")
    except (tarfile.TarError, *_STREAM_ERRORS) as exc:
        reason = " ".join(str(exc).split())
        raise FetchError(f"{archive}: not a zip or tar archive, or truncated/corrupted ({reason})") from None


def _scan(archive: Path, opened: Any, kind: str, budget: _Budget, max_members: int, max_ratio: float
          ) -> list[_Member]:
    """Every member, checked (count, kinds, sizes and ratios against the budget). A tar is read
    to its end: its members' sizes are counted before their data is decompressed, the
    end-of-archive marker must be there and the compressed stream must end cleanly."""
    if kind == "zip":
        members = _zip_members(opened)
        if len(members) > max_members:
            raise UnsafeArchiveError(f"{archive}: {len(members)} members (limit {max_members})")
        for m in members:
            if m.kind == "file":
                _member_ratio(archive, m, max_ratio)
                budget.add(m.size, f"member {m.name!r}")
        return members
    members = []
    try:
        for ti in opened:                       # lazily: each header is checked before the next is sought
            members.append(_Member(ti.name, _tar_kind(ti), ti.size, None, ti))
            if len(members) > max_members:
                raise UnsafeArchiveError(f"{archive}: more than {max_members} members (limit)")
            budget.add(ti.size, f"member {ti.name!r}")
        raw = opened.fileobj
        raw.seek(opened.offset)
        end = raw.read(len(TAR_END))
        if end != TAR_END:
            last = f" after member {members[-1].name!r}" if members else ""
            raise FetchError(f"the tar archive ends{last} without its end-of-archive marker (truncated?)")
        for chunk in iter(lambda: raw.read(CHUNK), b""):        # the rest: padding, and the stream's own end
            budget.add(len(chunk), "the padding after the last member")
    except (UnsafeArchiveError, FetchError):
        raise
    except _STREAM_ERRORS as exc:
        raise FetchError(f"the archive is truncated or corrupted ({type(exc).__name__}: {exc})") from None
    return members


def check_archive(archive: Path, *, max_total_bytes: int = MAX_TOTAL_BYTES, max_members: int = MAX_MEMBERS,
                  max_ratio: float = MAX_RATIO) -> int:
    """Read ``archive`` to its end without writing anything; returns its member count. Raises
    :class:`FetchError` (truncated, corrupted) or :class:`UnsafeArchiveError` (over a limit)."""
    kind, opened = _open(Path(archive))
    with opened:
        members = _scan(Path(archive), opened, kind, _Budget(Path(archive), max_total_bytes, max_ratio),
                        max_members, max_ratio)
        if kind == "zip":
            try:
                bad = opened.testzip()          # every member decompressed and its CRC checked
            except _STREAM_ERRORS as exc:
                raise FetchError(f"the zip archive is truncated or corrupted ({type(exc).__name__}: {exc})") from None
            if bad is not None:
                raise FetchError(f"the zip archive is corrupted: member {bad!r} fails its CRC")
    return len(members)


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


def _copy_member(archive: Path, src: Any, m: _Member, path: Path, budget: _Budget, max_ratio: float) -> None:
    """Stream one member to ``path`` (via a temporary file), within its declared size and the budget."""
    tmp = path.with_name(path.name + ".imubench-tmp")
    n = 0
    try:
        with src, open(tmp, "wb") as out:
            while chunk := src.read(CHUNK):
                n += len(chunk)
                if n > m.size:
                    raise UnsafeArchiveError(f"{archive}: member {m.name!r} yields more than its declared "
                                             f"{m.size} bytes")
                if m.packed is not None and n > max_ratio * max(m.packed, 1) + RATIO_SLACK_BYTES:
                    raise UnsafeArchiveError(f"{archive}: member {m.name!r} expands over {max_ratio:.0f}:1 "
                                             "(limit): a decompression bomb?")
                budget.add(len(chunk), f"member {m.name!r}")
                out.write(chunk)
        if n != m.size:
            raise FetchError(f"{archive}: member {m.name!r} has {n} of its {m.size} bytes (truncated archive?)")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def extract_archive(archive: Path, target: Path, *, strip: int = 0, max_total_bytes: int = MAX_TOTAL_BYTES,
                    max_members: int = MAX_MEMBERS, max_ratio: float = MAX_RATIO) -> list[Path]:
    """Extract ``archive`` into ``target`` after checking every member; returns the files written.

    Every format (zip, tar, tar.gz/bz2/xz) and every member is held to ``max_total_bytes`` and to
    ``max_ratio`` × the archive's size, while the members are listed (declared sizes) and again
    while their bytes are streamed out. A tar is read to its end before anything is written
    (:func:`_scan`). If extraction fails part-way, the files it wrote are deleted again.
    """
    archive = Path(archive)
    kind, opened = _open(archive)
    target = Path(target)
    target.mkdir(parents=True, exist_ok=True)
    with opened:
        members = _scan(archive, opened, kind, _Budget(archive, max_total_bytes, max_ratio), max_members, max_ratio)
        plan: list[tuple[_Member, Path]] = []
        for m in members:
            if m.kind not in ("file", "dir"):
                raise UnsafeArchiveError(f"{archive}: member {m.name!r} is a {m.kind}; links and special files "
                                         "are refused")
            path = _target_path(target, m.name, strip)
            if path is not None:
                plan.append((m, path))
        budget = _Budget(archive, max_total_bytes, max_ratio)
        written: list[Path] = []
        try:
            for m, path in plan:
                if m.kind == "dir":
                    path.mkdir(parents=True, exist_ok=True)
                    continue
                path.parent.mkdir(parents=True, exist_ok=True)
                src = opened.open(m.handle) if kind == "zip" else opened.extractfile(m.handle)
                if src is None:
                    raise UnsafeArchiveError(f"{archive}: member {m.name!r} has no data")
                _copy_member(archive, src, m, path, budget, max_ratio)
                written.append(path)
        except _STREAM_ERRORS as exc:
            for p in written:
                p.unlink(missing_ok=True)
            raise FetchError(f"{archive}: truncated or corrupted archive ({type(exc).__name__}: {exc}); "
                             f"the {len(written)} files extracted before were deleted") from None
        except FetchError:
            for p in written:
                p.unlink(missing_ok=True)
            raise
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
        check = (lambda p: check_archive(p, **limits)) if d.extract else None
        path, sha = download(d.url, cache / d.filename, d.sha256, progress=progress, check=check)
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

