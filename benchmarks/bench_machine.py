"""What this machine's cores give together: each workload runs alone in one process, then as two
identical processes at once, and the table shows each copy's speed beside the other against
its speed alone. Twice that is the ceiling of any two-worker or two-thread speed-up of that kind
of work here (a machine whose vCPUs share a physical core's execution units shows far less than
2). Workloads: a pure-Python loop, imubench's scalar Madgwick kernel (one dependency chain) and
its lock-step grid kernel (AVX2, 32 settings), on a synthetic trial, with numba's cache warm."""
from __future__ import annotations

import json
import os
import subprocess
import sys

from .common import REPO, describe, user_env

#: run in a new process: WORKLOAD's task after a warm-up, repeated for about SECONDS of CPU; prints
#: the tasks per wall second
_TASK = """
import json, sys, time
workload, seconds = sys.argv[1], float(sys.argv[2])
if workload == "python loop":
    def task():
        s = 0
        for i in range(200_000):
            s += i * i % 7
        return s
else:
    import imubench
    from imubench.estimators import get_estimator
    trial = [t for t in imubench.load_dataset("synthetic") if t.name == "combined_286hz"][0]
    est = get_estimator("madgwick")
    if workload == "scalar filter kernel":
        task = lambda: est.estimate(trial)
    else:
        settings = [{"beta": 0.01 + 0.01 * k} for k in range(32)]
        task = lambda: est.estimate_grid([trial], settings)
task()
c0, t0, n = time.process_time(), time.perf_counter(), 0
while time.process_time() - c0 < seconds:
    task()
    n += 1
print(json.dumps(n / (time.perf_counter() - t0)))
"""

WORKLOADS = ("python loop", "scalar filter kernel", "SIMD grid kernel")


def _load() -> str:
    return ", ".join(f"{x:.1f}" for x in os.getloadavg())


def _start(workload: str, seconds: float, env: dict) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _TASK, workload, str(seconds)], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> float:
    out, err = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"benchmark task failed ({proc.returncode}): {err[-2000:]}")
    return json.loads(out.strip().splitlines()[-1])


def run(quick: bool = False) -> dict:
    seconds = 0.3 if quick else 4.0
    rounds = 1 if quick else 3
    env = user_env(NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", IMUBENCH_THREADS="1")
    load_before = _load()
    rows = []
    for workload in WORKLOADS:
        alone, paired = [], []
        for _ in range(rounds):  # alone and paired in alternation, so a drifting load hits both
            alone.append(_result(_start(workload, seconds, env)))
            pair = [_start(workload, seconds, env) for _ in range(2)]
            paired.append(min(_result(p) for p in pair))
        a, p = sorted(alone)[len(alone) // 2], sorted(paired)[len(paired) // 2]
        rows.append({"workload": workload, "alone (tasks/s)": a, "each of two at once (tasks/s)": p,
                     "per-copy speed, two at once / alone": p / a, "ceiling of a 2-way speed-up": 2 * p / a})
    return {
        "title": "The machine: what two processes at once give",
        "description": describe(__doc__),
        "tables": {f"Each workload alone and as two processes at once ({os.cpu_count()} vCPUs, medians of "
                   f"{rounds} rounds in alternation, wall time)": rows},
        "notes": [f"load average {load_before} before and {_load()} after (1, 5, 15 min): a load above 0 before "
                  "means another process shared the cores",
                  "the slower copy of each pair counts: a two-worker run waits for its slower worker",
                  "numba, torch and imubench's grid threads are held to one thread per process "
                  "(NUMBA_NUM_THREADS=1, OMP_NUM_THREADS=1, IMUBENCH_THREADS=1)"],
    }
