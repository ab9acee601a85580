"""End to end: wall time and peak memory of `imubench run` with every classical estimator over all
local BROAD and RepoIMU trials; 1 vs 2 worker processes, cold vs warm cache; linear scaling."""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pandas as pd
import psutil

import imubench
from imubench.core import codehash
from imubench.datasets import trialcache
from imubench.datasets.base import get_dataset, parse_dataset_spec
from imubench.estimators.base import estimator_class

from .common import data_root, user_env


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


def timed_run(args: list[str], env: dict, memory: bool = False) -> dict:
    """Run the imubench CLI in a subprocess: its wall time, and with ``memory`` the peak RSS of its
    whole process tree, sampled every 50 ms. The sampler walks every process of the machine (~4 ms
    of CPU per sample, 8% of a CPU on this host), which would slow a run whose workers use every
    CPU and not a run that leaves one free: the timed runs carry none, and memory is measured in
    runs of its own."""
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
    if memory:
        th.start()
    _, err = proc.communicate()
    stop.set()
    if memory:
        th.join()
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        raise RuntimeError(f"imubench run failed ({proc.returncode}): {err.decode()[-2000:]}")
    return {"wall_s": round(wall, 3), "peak_rss_mib": round(peak / 2**20, 1) if memory else None,
            "exit": proc.returncode}


def remember_data(datasets: str, root: str | None, memo: str, trial_cache: str) -> None:
    """Fill the hash memo ``memo`` with the fingerprints of every trial of ``datasets``, and the
    decoded-trial cache ``trial_cache`` with the trials as a run reads them (annotated)."""
    envs = {codehash.HASH_MEMO_ENV: memo, trialcache.TRIAL_CACHE_ENV: trial_cache}
    old = {k: os.environ.get(k) for k in envs}
    os.environ.update(envs)
    try:
        for spec in datasets.split(","):
            name, split = parse_dataset_spec(spec)
            adapter = get_dataset(name, root)
            for trial in adapter.trials(split):
                adapter.fingerprint(trial)
                trialcache.cached_trial(adapter, trial, annotated=True)
        codehash.hash_memo().save()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k)
            else:
                os.environ[k] = v


def run(quick: bool = False) -> dict:
    root = data_root()
    ests = classical_estimators()
    if quick or root is None:
        datasets, trials, extra = "synthetic", "static_tilted_100hz", ["--data-root", "."]
        ests = ests[:1]
    else:
        datasets, trials, extra = "broad,repoimu", None, ["--data-root", str(root)]
    base = ["-e", ",".join(ests), "-d", datasets, *extra] + (["-t", trials] if trials else [])
    reps = 1 if quick else 5
    pairs = 1 if quick else 5
    rows, scaling, warm_walls = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        # first, a run on a machine that never saw the data: no remembered hashes, no decoded trials
        env = user_env(IMUBENCH_HASH_MEMO=str(Path(tmp) / "first.memo"),
                       IMUBENCH_TRIAL_CACHE=str(Path(tmp) / "first-trials"), IMUBENCH_CACHE=str(Path(tmp) / "cache0"))
        # (its memory sampled in the timed run itself: its one worker leaves a CPU free for the sampler)
        first = timed_run(base + ["-j", "1", "--out", str(Path(tmp) / "first")], env, memory=True)
        # then the data hashes and decoded trials are remembered for every run (as on a user's
        # machine after the first run over that data); cold = an empty result cache
        env = user_env(IMUBENCH_HASH_MEMO=str(Path(tmp) / "hashes.memo"),
                       IMUBENCH_TRIAL_CACHE=str(Path(tmp) / "trials"))
        remember_data(datasets, None if quick or root is None else str(root), env["IMUBENCH_HASH_MEMO"],
                      env["IMUBENCH_TRIAL_CACHE"])
        # cold 1 and 2 workers in alternation, `pairs` times (this host's speed drifts by tens of
        # per cent within minutes: one pair measured the drift as often as the speed-up), medians
        # with them, 2 spawned workers (IMUBENCH_START_METHOD=spawn: each a fresh interpreter, the pool
        # before the fork server) as the previous code path
        cold: dict[int | str, list[dict]] = {1: [], 2: [], "2s": []}
        for i in range(pairs):
            for key in (1, 2, "2s"):
                jobs = 2 if key == "2s" else key
                run_env = dict(env, IMUBENCH_CACHE=str(Path(tmp) / f"cache{key}-{i}"),
                               **({"IMUBENCH_START_METHOD": "spawn"} if key == "2s" else {}))
                out = Path(tmp) / (f"cold{key}" if i == 0 else f"cold{key}-{i}")
                r = timed_run(base + ["-j", str(jobs), "--out", str(out)], run_env)
                r["job_s"] = float(pd.read_csv(out / "metrics.csv")["duration_s"].sum())
                phases = json.loads((out / "manifest.json").read_text())["phases_s"]
                r["pool_s"], r["first_s"] = phases["computing"], phases["first_result"]
                cold[key].append(r)
        # peak memory: one more cold run of each, sampled (not timed)
        peaks = {key: timed_run(base + ["-j", str(2 if key == "2s" else key), "--out", str(Path(tmp) / f"mem{key}")],
                                dict(env, IMUBENCH_CACHE=str(Path(tmp) / f"mem-cache{key}"),
                                     **({"IMUBENCH_START_METHOD": "spawn"} if key == "2s" else {})),
                                memory=True)["peak_rss_mib"] for key in cold}
        results = {key: {k: statistics.median(r[k] for r in runs) for k in ("wall_s", "job_s", "pool_s", "first_s")}
                   | {"peak_rss_mib": peaks[key]} for key, runs in cold.items()}
        pair_ratios = [a["wall_s"] / b["wall_s"] for a, b in zip(cold[1], cold[2], strict=True)]
        spawn_ratios = [a["wall_s"] / b["wall_s"] for a, b in zip(cold["2s"], cold[2], strict=True)]
        # warm: the first 2-worker run again (none is started: every job is cached), so its metrics.csv
        # must equal that run's but the `cached` column (a later pair's entries hold its own durations)
        env["IMUBENCH_CACHE"] = str(Path(tmp) / "cache2-0")
        for i in range(reps):
            warm_walls.append(timed_run(base + ["-j", "2", "--out", str(Path(tmp) / f"warm{i}")], env))
        warm_peak = timed_run(base + ["-j", "2", "--out", str(Path(tmp) / "warm-mem")], env,
                              memory=True)["peak_rss_mib"]
        rows.append({"workers": "1, first run", "cold wall (s)": first["wall_s"],
                     "peak RSS cold (MiB)": first["peak_rss_mib"]})
        for key, label in ((1, 1), (2, 2), ("2s", "2, spawned (before)")):
            rows.append({"workers": label, "cold wall (s)": results[key]["wall_s"],
                         "peak RSS cold (MiB)": results[key]["peak_rss_mib"],
                         "estimate() s, sum over jobs": round(results[key]["job_s"], 2),
                         "pool phase (s)": round(results[key]["pool_s"], 2),
                         "to the first result (s)": round(results[key]["first_s"], 2),
                         "outside the pool (s)": round(results[key]["wall_s"] - results[key]["pool_s"], 2)})
        speedup = results[1]["wall_s"] / results[2]["wall_s"]
        warm_s = sorted(w["wall_s"] for w in warm_walls)
        warm_median = warm_s[len(warm_s) // 2]
        rows.append({"workers": "warm (2)", "cold wall (s)": None, "peak RSS cold (MiB)": None,
                     "warm wall median (s)": warm_median, "warm wall min (s)": warm_s[0],
                     "peak RSS warm (MiB)": warm_peak})
        cold_df, warm_df = (pd.read_csv(Path(tmp) / d / "metrics.csv").drop(columns="cached")
                            for d in ("cold2", "warm0"))
        identical = cold_df.equals(warm_df)
        factors = (1, 2) if quick else (1, 2, 4)
        for k in factors:
            copies = ",".join(str(i) for i in range(k))
            walls = {}
            # the largest workload also with 1 worker (run first, then 2): how the 2-worker speed-up
            # grows once the fixed start-up and report are a smaller part of the run
            for jobs in (1, 2) if k == factors[-1] else (2,):
                env["IMUBENCH_CACHE"] = str(Path(tmp) / f"scale{k}-{jobs}")
                # the sweep command repeats every trial k times through the no-op `copy` transform
                cmd = [str(Path(sys.executable).with_name("imubench")), "sweep", *base, "--vary", f"copy={copies}",
                       "-j", str(jobs), "--out", str(Path(tmp) / f"scale{k}-{jobs}")]
                t0 = time.perf_counter()
                subprocess.run(cmd, env=env, check=True, capture_output=True)
                walls[jobs] = time.perf_counter() - t0
            scaling.append({"data": f"{k}x", "wall (s)": round(walls[2], 2),
                            "wall / (1x wall)": None, "ideal": k,
                            "wall, 1 worker (s)": round(walls[1], 2) if 1 in walls else None,
                            "1 worker / 2 workers": round(walls[1] / walls[2], 2) if 1 in walls else None})
        for r in scaling:
            r["wall / (1x wall)"] = round(r["wall (s)"] / scaling[0]["wall (s)"], 2)
    print(f"warm re-run: {warm_median:.3f} s wall (median of {reps}; min {warm_s[0]:.3f} s)", flush=True)
    print(f"cold, 2 workers against 1: {speedup:.2f}x ({results[1]['wall_s']:.2f} s / "
          f"{results[2]['wall_s']:.2f} s, medians of {pairs}; pairs {', '.join(f'{x:.2f}' for x in pair_ratios)})",
          flush=True)
    slowdown = results[2]["job_s"] / results[1]["job_s"]
    pool_ratio = results[1]["pool_s"] / results[2]["pool_s"]
    outside = [results[k]["wall_s"] - results[k]["pool_s"] for k in (1, 2)]
    serial = results[1]["wall_s"] - results[1]["job_s"]
    fork_gain = results["2s"]["wall_s"] / results[2]["wall_s"]
    return {
        "title": "End to end: imubench run over the local datasets",
        "description": (f"`imubench run -e {','.join(ests)} -d {datasets}` in a subprocess (numba kernels already "
                        "compiled into its on-disk cache; '1, first run' = no data hashes remembered and no "
                        "trial decoded yet, as on a machine that never saw the data; then data hashes and decoded "
                        "trials are remembered, as after a user's first run; cold = empty result "
                        f"cache, warm = the same run again, {reps} times). Peak RSS: the whole process tree, sampled "
                        "every 50 ms in one more run of each configuration, not in the timed runs (the sampler "
                        "takes ~8% of a CPU, which a run whose workers use every CPU would pay and a 1-worker "
                        "run would not); the first run is timed and sampled at once (its one worker leaves a "
                        "CPU free)."),
        "estimators": ests, "datasets": datasets,
        "speedup_2_workers": round(speedup, 2), "warm_wall_s": warm_median,
        "forkserver_vs_spawn_2_workers": round(fork_gain, 2),
        "tables": {"Wall time and memory": rows, "Scaling (2 workers, trials repeated)": scaling},
        "speedup_2_workers_largest": scaling[-1]["1 worker / 2 workers"],
        "notes": [f"speed-up with 2 workers (cold): {speedup:.2f}x (target >= 1.8x), the medians of {pairs} runs each "
                  f"in alternation (the pairs' own ratios: {', '.join(f'{x:.2f}' for x in pair_ratios)})",
                  f"what bounds it, measured in the same runs: the jobs' estimate() calls (column 'estimate() s, "
                  f"sum over jobs') took {results[1]['job_s']:.2f} s in one worker and {results[2]['job_s']:.2f} s "
                  f"summed over two workers running at once, {slowdown:.2f}x as much (each worker loads the "
                  f"kernels its jobs call from numba's cache, and the two processes share the machine's caches "
                  f"and memory bandwidth, on a shared host its cores too), so the jobs alone, split perfectly, "
                  f"cannot run faster than 2 / {slowdown:.2f} = {2 / slowdown:.2f}x; around them, {serial:.2f} s "
                  "of the 1-worker wall time is not inside a job's estimate() (interpreter and imports, "
                  "planning, the fork server's start-up, trial loading, metrics, cache writes, tables, "
                  "boxplots), and the parent's part of it (start-up, planning, the tables and boxplots after "
                  "the last job) does not shrink with more workers",
                  f"the ceiling, from the manifests of the same runs (phases_s: 'computing' is the pool phase, "
                  f"from the first task submitted to the last result): the pool phase alone scales "
                  f"{pool_ratio:.2f}x ({results[1]['pool_s']:.2f} / {results[2]['pool_s']:.2f} s), and it includes "
                  f"the workers' start, which is serial in both runs (first result after "
                  f"{results[1]['first_s']:.2f} / {results[2]['first_s']:.2f} s: the fork server's interpreter, "
                  f"imports and numba start-up, then the first trial's jobs); outside it the parent spends "
                  f"{outside[0]:.2f} / {outside[1]:.2f} s (interpreter, imports, planning, metrics, tables, "
                  f"boxplots), the same with any number of workers. "
                  + (f"For 1.8x with these pool phases, the part outside the pool would have to be at most "
                     f"{(results[1]['pool_s'] - 1.8 * results[2]['pool_s']) / 0.8:.2f} s in both runs"
                     if pool_ratio > 1.8 else
                     "So even with nothing outside the pool the 2-worker run could not reach 1.8x here"),
                  f"with {scaling[-1]['data']} the trials (the sweep command, each trial repeated), 2 workers take "
                  f"{scaling[-1]['wall (s)']:.2f} s against {scaling[-1]['wall, 1 worker (s)']:.2f} s with 1: "
                  f"{scaling[-1]['1 worker / 2 workers']:.2f}x (one run each, 1 worker first); the parts that do not "
                  "shrink with more workers are then a smaller share of the run",
                  f"lever, warm workers (runner/executors.pool_context): 2 workers forked from a fork server that "
                  f"imported the job modules and initialised numba once, against 2 spawned workers that each "
                  f"do it (IMUBENCH_START_METHOD=spawn, the pool before): {results[2]['wall_s']:.2f} s against "
                  f"{results['2s']['wall_s']:.2f} s cold wall ({fork_gain:.2f}x; pairs "
                  f"{', '.join(f'{x:.2f}' for x in spawn_ratios)}), estimate() summed over the jobs "
                  f"{results[2]['job_s']:.2f} s against {results['2s']['job_s']:.2f} s (a spawned worker's first "
                  "jobs include its numba start-up)",
                  f"warm re-run: {warm_median:.2f} s, median of {reps} (target < 1.0 s)",
                  f"warm metrics.csv identical to the cold run's (but the `cached` column): {identical}",
                  f"peak RSS: {max(r['peak_rss_mib'] for r in results.values()):.0f} MiB (target < 2048 MiB)",
                  "every timed command runs with Python's bytecode cache on, as a user's does "
                  "(benchmarks.common.user_env: without it imubench's modules are recompiled at every start)",
                  "levers of a cold run: trials come from the decoded-trial cache once a first run has decoded "
                  "them (docs/running.md; the '1, first run' row decodes every file and runs the data checks); "
                  "a worker process imports no pandas or pyarrow (about 0.5 s less start-up per worker); "
                  "a run starts the fork server at the first job it has to compute (runner/executors."
                  "start_pool_server), so the workers' imports overlap the rest of the planning, and `imubench "
                  "run` kills it once the jobs are done (stop_pool_server): left to notice its parent's exit, it "
                  "tore its interpreter down for ~0.3 s with the command's output still open, and the wall "
                  "times here (and a pipe's, a CI log's) wait for that end-of-file; "
                  "the parent plans without pandas, pyarrow and matplotlib and imports them in a background "
                  "thread once a job is left to compute, while the workers start (cli/run.py), so neither the "
                  "pool's start nor the tables and boxplots after the last job wait for them; the dataset "
                  "catalogues, looked up per job, cost one stat per file (datasets/config.catalogs, a file's "
                  "device and inode instead of Path.resolve(): 157 -> 61 ms per 2000 calls, measured apart "
                  "on 2026-12-24)",
                  "levers of a warm re-run: the per-trial tables are split to the terminal's width from one "
                  "measurement per column (it was one per candidate part, quadratic in the columns) and each "
                  "cell's markup is parsed once (report/terminal.py): printing this suite's two tables at 80 "
                  "columns went from 0.38 to 0.21 s (measured apart, 2026-12-23), byte-identical output at 60 to "
                  "200 columns, with and without colour",
                  "on a warm re-run, importing numpy, pandas and pyarrow is most of the time"],
    }
