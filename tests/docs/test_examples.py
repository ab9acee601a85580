"""The examples in README.md and docs/*.md run as written, and shown outputs match.

Every fenced block tagged ``sh``/``bash``/``console`` runs in bash (``set -e``), every ``python``
block in a fresh interpreter; the blocks of one file run in order in one working directory (so a
later block sees the run directories of an earlier one), beside a ``shared`` link to the real data
(``../shared/data`` works as in the checkout). An HTML comment on the line(s) just before a block
says how to treat it:

- ``<!-- docs: skip REASON -->`` — not run here (the reason is printed as the skip reason);
- ``<!-- docs: needs-data -->`` — run only when ../shared/data is present (CI has it);
- ``<!-- docs: run COMMAND -->`` — run COMMAND in place of the block (e.g. what ``make demo`` runs);
- ``<!-- docs: given FILE ... -->`` — the block names files a user brings (their plugin, their
  recordings): the test makes them first (:data:`GIVEN`), then runs the block as written;
- ``<!-- docs: output -->`` before an untagged block — the output of the block before it, compared
  line by line after stripping trailing spaces; a line ``...`` in the documented output stands for
  any number of lines.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared"
#: pages with a test of their own, which also checks what the page's outputs mean
DEDICATED = {"docs/your-estimator.md": "tests/docs/test_your_estimator.py",
             "docs/your-data.md": "tests/datasets/test_your_data_doc.py"}
DOCS = [p for p in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
        if str(p.relative_to(REPO)) not in DEDICATED]
#: an untagged block whose first command line starts so is an example that must be tagged
_COMMAND = re.compile(r"^\s*(\$ )?(imubench|python|make|pip|dask)\b")
RUN_LANGS = {"sh", "bash", "console", "shell", "python"}
_FENCE = re.compile(r"^```(\S*)\s*$")
_DIRECTIVE = re.compile(r"<!--\s*docs:\s*(skip|needs-data|run|output|given)\b\s*(.*?)\s*-->")
TIMEOUT_S = 600


def _plugin_file(target: Path) -> None:
    """docs/your-estimator.md's worked filter (its first python block, headed ``# myfilter.py``)."""
    code = next(b.text for b in blocks(REPO / "docs" / "your-estimator.md") if b.lang == "python")
    assert code.startswith("# myfilter.py"), "docs/your-estimator.md's first python block is no longer myfilter.py"
    target.write_text(code + "\n", encoding="utf-8")


def _recordings(target: Path) -> None:
    """The two CSV recordings of docs/your-data.md (tests/datasets/table_files.py writes them)."""
    sys.path.insert(0, str(REPO / "tests" / "datasets"))
    try:
        import table_files
    finally:
        sys.path.pop(0)
    table_files.write_doc_recordings(target)


#: the files a ``given`` directive may name, and how the test makes them in the working folder
GIVEN = {"myfilter.py": _plugin_file, "recordings/": _recordings}


@dataclass
class Block:
    path: Path
    line: int               # 1-based line of the opening fence
    lang: str
    text: str
    directive: str = ""
    argument: str = ""

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(REPO)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown file with the directive just above each."""
    lines = path.read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group(1).lower()
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        directive = argument = ""
        for k in (start - 1, start - 2):
            if k >= 0 and (d := _DIRECTIVE.search(lines[k])):
                directive, argument = d.group(1), d.group(2)
                break
            if k >= 0 and lines[k].strip():
                break
        out.append(Block(path, start + 1, lang, "\n".join(lines[start + 1:j]), directive, argument))
        i = j + 1
    return out


def _matches(expected: str, actual: str) -> bool:
    """``expected`` lines equal ``actual``'s in order; a line ``...`` matches any run of lines."""
    exp = [s.rstrip() for s in expected.strip("\n").splitlines()]
    act = [s.rstrip() for s in actual.strip("\n").splitlines()]
    pattern = "".join(r"(?:.*\n)*?" if s.strip() == "..." else re.escape(s) + r"\n" for s in exp)
    return re.fullmatch(pattern, "\n".join(act) + "\n") is not None


def _run(block: Block, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    if block.directive == "run":
        cmd = ["bash", "-c", "set -euo pipefail\n" + block.argument]
    elif block.lang == "python":
        cmd = [sys.executable, "-c", block.text]
    else:
        cmd = ["bash", "-c", "set -euo pipefail\n" + block.text]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT_S)


def _env(cwd: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("IMUBENCH_DATA", "COLUMNS")}
    env.update(PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}", COLUMNS="100",
               NO_COLOR="1", IMUBENCH_CACHE=str(cwd / ".cache"), PYTHONHASHSEED="0")
    return env


@pytest.mark.parametrize("path", DOCS, ids=[str(p.relative_to(REPO)) for p in DOCS])
def test_examples_run(path, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    if SHARED.is_dir():
        (tmp_path / "shared").symlink_to(SHARED)
    for name in ("datasets.toml",):
        shutil.copy(REPO / name, work / name)
    env = _env(work)
    failures, skipped, ran, last = [], [], 0, None
    for b in blocks(path):
        if b.directive == "output":
            if last is not None and not _matches(b.text, last.stdout):
                failures.append(f"{b.where}: documented output differs from what the block before printed:\n"
                                f"--- documented\n{b.text}\n--- printed\n{last.stdout}")
            continue
        if b.lang not in RUN_LANGS and b.directive != "run":
            first = next((ln for ln in b.text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")), "")
            if not b.lang and _COMMAND.match(first):
                failures.append(f"{b.where}: a command example in an untagged block: tag it ```sh (or ```python) "
                                "and, if it cannot run here, put <!-- docs: skip REASON --> above it")
            last = None
            continue
        if b.directive == "skip":
            skipped.append(f"{b.where}: {b.argument or 'not run'}")
            last = None
            continue
        if b.directive == "needs-data" and not (SHARED / "data").is_dir():
            skipped.append(f"{b.where}: needs ../shared/data")
            last = None
            continue
        if b.directive == "given":
            for name in b.argument.split():
                if name not in GIVEN:
                    pytest.fail(f"{b.where}: docs: given {name}: the test cannot make it (known: {', '.join(GIVEN)})")
                if not (work / name).exists():
                    GIVEN[name](work / name)
        last = _run(b, work, env)
        ran += 1
        if last.returncode != 0:
            failures.append(f"{b.where}: exit {last.returncode}\n{last.stdout[-2000:]}\n{last.stderr[-3000:]}")
    if failures:
        pytest.fail("\n\n".join(failures), pytrace=False)
    if not ran:
        pytest.skip("no runnable examples" + (f" ({'; '.join(skipped)})" if skipped else ""))


def test_directive_parser_and_matcher():
    """The parser finds the directive above a block and the output matcher honours ``...``."""
    sample = REPO / "tests" / "docs" / "_docs_sample.md"
    try:
        sample.write_text("text\n<!-- docs: skip slow -->\n```sh\nimubench train\n```\n\n```python\nprint(1)\n```\n")
        bs = blocks(sample)
    finally:
        sample.unlink()
    assert [(b.lang, b.directive, b.argument, b.text) for b in bs] == [("sh", "skip", "slow", "imubench train"),
                                                                        ("python", "", "", "print(1)")]
    try:
        sample.write_text("<!-- docs: given myfilter.py recordings/ -->\n```sh\nimubench run\n```\n")
        [given] = blocks(sample)
    finally:
        sample.unlink()
    assert (given.directive, given.argument.split()) == ("given", ["myfilter.py", "recordings/"])
    assert set(given.argument.split()) <= set(GIVEN)
    assert _matches("a\n...\nd", "a\nb\nc\nd\n")
    assert _matches("a  \nb", "a\nb")
    assert not _matches("a\nb", "a\nc")
    assert not _matches("a\n...\nd", "a\nb\nc")
