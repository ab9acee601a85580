"""Timing helpers shared by the benchmarks: alternate candidates, repeat, take medians."""
from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def user_env(**extra: str) -> dict[str, str]:
    """The environment for a timed ``imubench`` subprocess: this one's, plus ``extra``, with Python's
    bytecode cache on. Sandboxes and CI images often set ``PYTHONDONTWRITEBYTECODE=1``; an editable
    install then recompiles imubench's ~65 modules (about 0.2 s) at every start, which no user with
    a pip-installed wheel (compiled at installation) or a default Python pays."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(extra)
    return env


def data_root() -> Path | None:
    """The real-data root ($IMUBENCH_DATA or ../shared/data), None when absent."""
    env = os.environ.get("IMUBENCH_DATA")
    for cand in ([Path(env)] if env else []) + [SHARED_DATA]:
        if cand.is_dir():
            return cand
    return None


def compare(candidates: dict[str, Callable[[], Any]], repeats: int = 5, warmup: int = 1) -> dict[str, dict]:
    """Run every candidate ``warmup`` times, then ``repeats`` rounds in alternation
    (a, b, c, a, b, c, …) so machine noise hits all alike. Returns median and all times (s)."""
    for _ in range(warmup):
        for fn in candidates.values():
            fn()
    times: dict[str, list[float]] = {k: [] for k in candidates}
    for _ in range(repeats):
        for name, fn in candidates.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {k: {"median_s": statistics.median(v), "times_s": v} for k, v in times.items()}


def describe(doc: str) -> str:
    """A benchmark module's description for docs/performance.md: its docstring's first
    paragraph on one line (not its first line, which cut sentences in half)."""
    return " ".join(doc.strip().split("\n\n")[0].split())
