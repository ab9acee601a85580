"""docs/your-estimator.md runs as written: its python and shell blocks, in order, in an empty
folder (the first python block is the plugin file it names in its first line)."""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pandas as pd

DOC = Path(__file__).resolve().parents[2] / "docs" / "your-estimator.md"
BLOCK = re.compile(r"```(python|shell|toml)\n(.*?)```", re.S)


def blocks() -> list[tuple[str, str]]:
    return BLOCK.findall(DOC.read_text(encoding="utf-8"))


def _shell(code: str, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    cli = Path(sys.executable).with_name("imubench")
    args = shlex.split(code.replace("\\\n", " "))
    assert args[0] == "imubench", code
    return subprocess.run([str(cli), *args[1:]], cwd=cwd, env=env, capture_output=True, text=True, timeout=900)


def test_your_estimator_page_runs(tmp_path):
    env = dict(os.environ, COLUMNS="200", PYTHONPATH=os.pathsep.join([str(tmp_path), *sys.path]))
    found = blocks()
    assert [k for k, _ in found] == ["python", "shell", "shell", "shell", "python", "toml"]
    outputs = []
    for kind, code in found:
        if kind == "toml":
            assert 'myfilter = "mypkg.filters:MyFilter"' in code
            continue
        first = code.splitlines()[0]
        if kind == "python" and first.startswith("# ") and first.endswith(".py"):
            (tmp_path / first[2:]).write_text(code)
            continue
        if kind == "python":
            res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                                 timeout=600)
        else:
            res = _shell(code, tmp_path, env)
        assert res.returncode == 0, f"{code}\n{res.stdout}\n{res.stderr}"
        outputs.append(res.stdout)
    check, run, report, api = outputs
    assert "myfilter: 10 passed, 0 failed" in check and "FAIL" not in check
    df = pd.read_csv(tmp_path / "run-mine" / "metrics.csv")
    assert set(df["estimator"]) == {"myfilter", "myfilter@stiff", "madgwick"} and (df["status"] == "ok").all()
    stiff = df[df["estimator"] == "myfilter@stiff"]["params"].iloc[0]
    assert '"gain": 2.0' in stiff
    assert "| myfilter | myfilter@stiff |" in report.replace("  ", " ") or "myfilter@stiff" in report
    assert "madgwick" not in report.split("Estimators")[0]
    assert "['madgwick', 'myfilter(gain=0.2)']" in api
