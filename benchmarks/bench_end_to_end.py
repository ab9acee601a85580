"""End to end: wall time and peak memory of `imubench run` with every classical estimator over all
local BROAD and RepoIMU trials; 1 vs 2 worker processes, cold vs warm cache; linear scaling."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

import imubench
from imubench.estimators.base import estimator_class

from .common import data_root


def classical_estimators() -> list[str]:
    """Every registered classical filter except the pure-Python reference wrappers (ahrs-*)."""
    out = []
    for name in imubench.list_estimators():
        try:
            cls = estimator_class(name)
        except Exception:  # noqa: BLE001
            continue
        if cls.tags.family == "classical" and not name.startswith("ahrs"):
            out.append(name)
    return out


def timed_run(args: list[str], env: dict) -> dict:
    """Run the imubench CLI in a subprocess; wall time and peak RSS of its whole process tree."""
    cmd = [str(Path(sys.executable).with_name("imubench")), "run", "-q", *args]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak = 0
    stop = threading.Event()

    def sample():
        nonlocal peak
        p = psutil.Process(proc.pid)
        while not stop.is_set():
            try:
                total = p.memory_info().rss + sum(c.memory_info().rss for c in p.children(recursive=True))
                peak = max(peak, total)
            except psutil.Error:
                pass
            time.sleep(0.05)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    _, err = proc.communicate()
    stop.set()
    th.join()
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        raise RuntimeError(f"imubench run failed ({proc.returncode}): {err.decode()[-2000:]}")
    return {"wall_s": round(wall, 3), "peak_rss_mib": round(peak / 2**20, 1), "exit": proc.returncode}


def run(quick: bool = False) -> dict:
    root = data_root()
    ests = classical_estimators()
    if quick or root is None:
        datasets, trials, extra = "synthetic", "static_tilted_100hz", ["--data-root", "."]
        ests = ests[:1]
    else:
        datasets, trials, extra = "broad,repoimu", None, ["--data-root", str(root)]
    base = ["-e", ",".join(ests), "-d", datasets, *extra] + (["-t", trials] if trials else [])
    rows, scaling = [], []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ)
        results = {}
        for jobs in (1, 2):
            env["IMUBENCH_CACHE"] = str(Path(tmp) / f"cache{jobs}")
            cold = timed_run(base + ["-j", str(jobs), "--out", str(Path(tmp) / f"cold{jobs}")], env)
            warm = timed_run(base + ["-j", str(jobs), "--out", str(Path(tmp) / f"warm{jobs}")], env)
            results[jobs] = (cold, warm)
            rows.append({"workers": jobs, "cold wall (s)": cold["wall_s"], "warm wall (s)": warm["wall_s"],
                         "peak RSS cold (MiB)": cold["peak_rss_mib"], "peak RSS warm (MiB)": warm["peak_rss_mib"]})
        speedup = results[1][0]["wall_s"] / results[2][0]["wall_s"]
        factors = (1, 2) if quick else (1, 2, 4)
        for k in factors:
            copies = ",".join(str(i) for i in range(k))
            env["IMUBENCH_CACHE"] = str(Path(tmp) / f"scale{k}")
            # the sweep command repeats every trial k times through the no-op `copy` transform
            cmd = [str(Path(sys.executable).with_name("imubench")), "sweep", *base, "--vary", f"copy={copies}",
                   "-j", "2", "--out", str(Path(tmp) / f"scale{k}")]
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, check=True, capture_output=True)
            wall = time.perf_counter() - t0
            scaling.append({"data": f"{k}x", "wall (s)": round(wall, 2),
                            "wall / (1x wall)": None, "ideal": k})
        for r in scaling:
            r["wall / (1x wall)"] = round(r["wall (s)"] / scaling[0]["wall (s)"], 2)
    n_jobs = None
    return {
        "title": "End to end: imubench run over the local datasets",
        "description": (f"`imubench run -e {','.join(ests)} -d {datasets}` in a subprocess (numba kernels already "
                        "compiled into its on-disk cache; cold = empty result cache, warm = the same run again). "
                        "Peak RSS: the whole process tree, sampled every 50 ms."),
        "estimators": ests, "datasets": datasets, "n_jobs": n_jobs,
        "speedup_2_workers": round(speedup, 2),
        "tables": {"Wall time and memory": rows, "Scaling (2 workers, trials repeated)": scaling},
        "notes": [f"speed-up with 2 workers (cold): {speedup:.2f}x (target >= 1.7x)",
                  f"warm re-run (2 workers): {results[2][1]['wall_s']:.2f} s (target < 2 s)",
                  f"peak RSS: {max(r['peak RSS cold (MiB)'] for r in rows):.0f} MiB (target < 2048 MiB)"],
    }
