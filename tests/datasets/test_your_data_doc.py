"""docs/your-data.md as a new user follows it: its shell blocks run in order in an empty folder
holding the recordings it shows, and the outputs it shows are what they print."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import table_files

from imubench.datasets.table import TableDataset

DOC = Path(__file__).resolve().parents[2] / "docs" / "your-data.md"


def blocks() -> list[tuple[str, str]]:
    return re.findall(r"^```(\w+)\n(.*?)^```", DOC.read_text(encoding="utf-8"), flags=re.S | re.M)


def test_your_data_doc_runs_as_written(tmp_path):
    csv = table_files.write_doc_recordings(tmp_path / "recordings")
    bs = blocks()
    kinds = [k for k, _ in bs]
    assert kinds.count("sh") == 3, kinds
    head = bs[0][1].splitlines()
    assert csv[0].read_text().splitlines()[:len(head)] == head        # the recordings shown are the ones used
    env = {k: v for k, v in os.environ.items() if k not in ("IMUBENCH_CATALOG", "IMUBENCH_DATASETS_TOML")}
    env.update(COLUMNS="100", PYTHONPATH=str(DOC.parents[1]),
               PATH=os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")]))
    for i, (kind, body) in enumerate(bs):
        if kind != "sh":
            continue
        res = subprocess.run(["bash", "-e", "-c", body], cwd=tmp_path, env=env, capture_output=True, text=True)
        assert res.returncode == 0, (body, res.stdout, res.stderr)
        shown = bs[i + 1][1] if i + 1 < len(bs) and bs[i + 1][0] == "text" else ""
        printed = {ln.strip() for ln in res.stdout.splitlines()}
        for line in shown.splitlines():
            assert line.strip() in printed, (body, line, res.stdout)
    assert (tmp_path / "results" / "mine" / "boxplot_mine_inclination.png").is_file()


def test_the_entry_reference_lists_every_option_and_nothing_else():
    [ref] = [body for kind, body in blocks() if kind == "toml"]
    entry = tomllib.loads(ref.replace("NAME", "x"))["datasets"]["x"]
    assert entry["adapter"] == "table"
    assert set(entry["options"]) | {"fs"} == set(TableDataset.default_options)

