"""Speed where users wait (issue 17): estimate() against its raw kernel, the lock-step grid kernels
against the scalar loop over settings, the metric pass of a grid, the EKF against its previous
array and dense kernels, the window models' batch size and Model A's inference; each lever against
the code path it replaced."""
from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

import numpy as np

import imubench
from imubench.core import fastmetrics as FM
from imubench.core.parallel import LANES, run_chunks
from imubench.estimators import get_estimator
from imubench.estimators.classical._common import NO_MAG, initial_attitude, read_only, sample_periods

from .baselines import (
    ekf_kernel_arrays,
    ekf_kernel_dense,
    grid_metrics_v1,
    madgwick_grid_kernel_v1,
    mahony_grid_kernel_v1,
    modela_before,
    modelc_before,
)
from .common import compare, data_root, describe, user_env

TITLE = "Speed levers: estimate() overhead, grid kernels, metric pass, EKF, window-model batch"

FILTERS = ("madgwick", "madgwick9d", "mahony", "mahony9d", "ekf", "ekf9d")
REPO = Path(__file__).resolve().parents[1]
GRID_AXIS = {"madgwick": "beta", "madgwick9d": "beta", "mahony": "kp", "mahony9d": "kp"}


def _trials(quick: bool):
    root = data_root()
    if root is not None and not quick:
        return imubench.load_dataset("broad", data_root=root, trials="0[1-9]_*"), "BROAD trials 01–09"
    return imubench.load_dataset("synthetic")[:3], "synthetic trials (no real data found)"


def _kernel_call(est, tr):
    """The raw kernel on prepared inputs (what estimate() must cost, plus nothing)."""
    s = tr.sensors()
    mag = tr.mag if est.use_mag else np.zeros((0, 3))
    dt = sample_periods(s)
    q0 = initial_attitude(s, est.use_mag)[None, None]
    rows = np.array([est.kernel_row(est.get_params())])
    starts = np.array([0, tr.n])

    def run():
        out = np.empty((1, tr.n, 4))
        est.kernel(tr.gyr, tr.acc, mag, dt, starts, q0, rows, out)
        return out
    return run


def _fortran_call(est, tr):
    """The previous path: Fortran-ordered trial arrays, copied to C order on every call."""
    f = [np.asfortranarray(a) for a in (tr.gyr, tr.acc, tr.mag if est.use_mag else np.zeros((0, 3)))]
    s = tr.sensors()

    def run():
        gyr, acc, mag = (np.ascontiguousarray(a) for a in f)
        out = np.empty((1, tr.n, 4))
        est.kernel(gyr, acc, mag, sample_periods(s), np.array([0, tr.n]), initial_attitude(s, est.use_mag)[None, None],
                   np.array([est.kernel_row(est.get_params())]), out)
        return out
    return run


def estimate_overhead(trials, repeats: int) -> list[dict]:
    rows = []
    for name in FILTERS:
        est = get_estimator(name)
        raw = [_kernel_call(est, tr) for tr in trials]
        old = [_fortran_call(est, tr) for tr in trials]
        t = compare({"kernel": lambda: [r() for r in raw],
                     "estimate()": lambda e=est: [e.estimate(tr) for tr in trials],
                     "previous (F-order copies)": lambda: [r() for r in old]}, repeats=repeats)
        k = t["kernel"]["median_s"]
        rows.append({"filter": name, "kernel s": k, "estimate() s": t["estimate()"]["median_s"],
                     "estimate() / kernel speed": k / t["estimate()"]["median_s"],
                     "previous / kernel speed": k / t["previous (F-order copies)"]["median_s"]})
    return rows


def _timed(candidates: dict, repeats: int) -> dict[str, dict[str, float]]:
    """Medians of wall time and of the calling thread's CPU time (s) per candidate, run in
    alternation after one warm-up round. CPU time is the honest figure for a one-thread candidate
    on a shared machine (it does not count the time others hold the core); a multi-threaded
    candidate is judged by its wall time."""
    for fn in candidates.values():
        fn()
    wall: dict[str, list[float]] = {k: [] for k in candidates}
    cpu: dict[str, list[float]] = {k: [] for k in candidates}
    for _ in range(repeats):
        for name, fn in candidates.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            fn()
            cpu[name].append(time.thread_time() - c0)
            wall[name].append(time.perf_counter() - t0)
    return {k: {"wall": statistics.median(wall[k]), "cpu": statistics.median(cpu[k])} for k in candidates}


def grid_inputs(trials, name: str, n_set: int = 30):
    """A grid call's inputs over ``trials`` concatenated (read-only, as estimate_grid passes them):
    ``(est, gyr, acc, mag, dt, starts, params, q0)``, ``n_set`` settings of the filter's gain
    (:data:`GRID_AXIS`) from 0.01 to 0.3 (beta) or 3.0 (kp)."""
    cat = lambda arrs: read_only(np.concatenate(arrs))  # noqa: E731
    est = get_estimator(name)
    axis = GRID_AXIS[name]
    gyr, acc = cat([t.gyr for t in trials]), cat([t.acc for t in trials])
    mag = cat([t.mag for t in trials]) if est.use_mag else NO_MAG
    dt = cat([sample_periods(t.sensors()) for t in trials])
    starts = np.concatenate([[0], np.cumsum([t.n for t in trials])]).astype(np.int64)
    settings = [{axis: v} for v in np.linspace(0.01, 0.3 if axis == "beta" else 3.0, n_set)]
    prm = np.array([est.kernel_row({**est.get_params(), **s}) for s in settings])
    q0 = np.stack([np.stack([initial_attitude(t.sensors(), est.use_mag) for t in trials])] * n_set)
    return est, gyr, acc, mag, dt, starts, prm, q0


def grid_kernels(trials, repeats: int, n_set: int = 30) -> list[dict]:
    """The scalar kernel over settings (the loop before lock-step), the previous lock-step kernel
    (benchmarks/baselines.py: unpadded, one thread) and today's, on 1 and 2 threads; one call over
    all trials; output bits compared with the scalar loop's."""
    rows = []
    previous = {"madgwick": madgwick_grid_kernel_v1, "mahony": mahony_grid_kernel_v1}
    for name in GRID_AXIS:
        est, gyr, acc, mag, dt, starts, prm, q0 = grid_inputs(trials, name, n_set)
        n = len(gyr)
        aos = np.empty((n_set, n, 4))
        soa = {k: np.empty((n, 4, n_set)) for k in ("previous", "1 thread", "2 threads")}
        old = previous[name.replace("9d", "")]

        def now(threads, out, est=est, mag=mag, prm=prm, q0=q0):
            run_chunks(lambda lo, hi: est.grid_kernel(gyr, acc, mag, dt, starts, q0, prm, out, lo, hi), n_set, LANES,
                       threads)
        t = _timed({"scalar": lambda: est.kernel(gyr, acc, mag, dt, starts, q0, prm, aos),
                    "previous": lambda: old(gyr, acc, mag, dt, starts, q0, prm, soa["previous"]),
                    "1 thread": lambda: now(1, soa["1 thread"]), "2 threads": lambda: now(2, soa["2 threads"])},
                   repeats)
        ref = aos.view(np.int64)
        same = all(np.array_equal(np.ascontiguousarray(v.transpose(2, 0, 1)).view(np.int64), ref) for v in soa.values())
        upd = n_set * n / 1e6
        rows.append({"filter": name, "settings": n_set, "samples": n,
                     "scalar loop M/s (cpu)": upd / t["scalar"]["cpu"],
                     "previous lock-step M/s (cpu)": upd / t["previous"]["cpu"],
                     "1 thread M/s (cpu)": upd / t["1 thread"]["cpu"],
                     "1 thread M/s (wall)": upd / t["1 thread"]["wall"],
                     "2 threads M/s (wall)": upd / t["2 threads"]["wall"],
                     "1 thread / scalar": t["scalar"]["cpu"] / t["1 thread"]["cpu"],
                     "1 thread / previous": t["previous"]["cpu"] / t["1 thread"]["cpu"],
                     "2 / 1 threads (wall)": t["1 thread"]["wall"] / t["2 threads"]["wall"], "bit-identical": same})
    return rows


def metric_pass(trials, repeats: int, n_set: int = 30) -> list[dict]:
    """The metric pass of a 30-setting grid over the trials' lock-step output: the previous pass
    (benchmarks/baselines.py: reorder, one libm pass per setting) and today's settings-innermost
    pass on 1 and 2 threads; the largest difference between the two (deg)."""
    est = get_estimator("madgwick")
    metrics = ("inclination", "total_aligned")
    views = [(tr, est.estimate_grid([tr], [{"beta": b} for b in np.linspace(0.01, 0.3, n_set)])[0]) for tr in trials]
    t = _timed({"previous": lambda: [grid_metrics_v1(v, tr.quat_ref, tr.eval_mask, metrics) for tr, v in views],
                "1 thread": lambda: [FM.grid_metrics(v, tr.quat_ref, tr.eval_mask, metrics, threads=1)
                                     for tr, v in views],
                "2 threads": lambda: [FM.grid_metrics(v, tr.quat_ref, tr.eval_mask, metrics, threads=2)
                                      for tr, v in views]}, repeats)
    cols = [FM.FAST_METRICS.index(m) for m in metrics]
    diff = max(float(np.nanmax(np.abs(grid_metrics_v1(v, tr.quat_ref, tr.eval_mask, metrics)[:, cols]
                                      - FM.grid_metrics(v, tr.quat_ref, tr.eval_mask, metrics)[:, cols])))
               for tr, v in views)
    work = n_set * sum(tr.n for tr, _ in views) / 1e6
    return [{"trials": len(views), "settings": n_set, "samples": sum(tr.n for tr, _ in views),
             "previous M/s (cpu)": work / t["previous"]["cpu"], "1 thread M/s (cpu)": work / t["1 thread"]["cpu"],
             "2 threads M/s (wall)": work / t["2 threads"]["wall"],
             "1 thread / previous": t["previous"]["cpu"] / t["1 thread"]["cpu"],
             "2 / 1 threads (wall)": t["1 thread"]["wall"] / t["2 threads"]["wall"], "max |Δ| deg": diff}]


def ekf(trials, repeats: int, twin_samples: int = 3000) -> list[dict]:
    """Today's scalar-step kernel against the array kernel it replaced and the dense kernel before
    that (benchmarks/baselines.py), one setting, all trials in one call, one thread; and the
    filterpy twin on the first ``twin_samples`` samples of the first trial."""
    rows = []
    gyr = np.concatenate([t.gyr for t in trials])
    acc = np.concatenate([t.acc for t in trials])
    n = len(gyr)
    dt = np.concatenate([sample_periods(t.sensors()) for t in trials])
    starts = np.concatenate([[0], np.cumsum([t.n for t in trials])]).astype(np.int64)
    cut = slice(0, min(twin_samples, trials[0].n))
    head = trials[0].replace(**{k: getattr(trials[0], k)[cut] for k in ("t", "gyr", "acc", "mag", "quat_ref",
                                                                         "eval_mask")})
    for name in ("ekf", "ekf9d"):
        est = get_estimator(name)
        mag = np.concatenate([t.mag for t in trials]) if est.use_mag else np.zeros((0, 3))
        q0 = np.stack([initial_attitude(t.sensors(), est.use_mag) for t in trials])[None]
        prm = np.array([est.kernel_row(est.get_params())])
        out = {k: np.empty((1, n, 4)) for k in ("dense", "arrays", "now")}
        load0 = os.getloadavg()[0]
        t = _timed({
            "dense": lambda: ekf_kernel_dense(gyr, acc, mag, dt, starts, q0, prm, out["dense"]),
            "arrays": lambda: ekf_kernel_arrays(gyr, acc, mag, dt, starts, q0, prm, out["arrays"]),
            "now": lambda: est.kernel(gyr, acc, mag, dt, starts, q0, prm, out["now"])}, repeats)
        load = (load0 + os.getloadavg()[0]) / 2
        twin = est.estimate(head)
        fp = get_estimator(name, backend="filterpy").estimate(head)
        sign = np.where(np.sum(twin * fp, axis=-1, keepdims=True) < 0, -1.0, 1.0)
        rows.append({"filter": name, "samples": n,
                     "dense M/s": n / t["dense"]["wall"] / 1e6, "array M/s": n / t["arrays"]["wall"] / 1e6,
                     "now M/s": n / t["now"]["wall"] / 1e6,
                     "now M/s (CPU time)": n / t["now"]["cpu"] / 1e6,
                     "× array": t["arrays"]["wall"] / t["now"]["wall"],
                     "× array (CPU time)": t["arrays"]["cpu"] / t["now"]["cpu"],
                     "× dense": t["dense"]["wall"] / t["now"]["wall"],
                     "bit-identical to array": bool(np.array_equal(out["arrays"].view(np.int64),
                                                                   out["now"].view(np.int64))),
                     "max |Δq| vs dense": float(np.max(np.abs(out["dense"] - out["now"]))),
                     f"max |Δq| vs filterpy ({head.n} samples)": float(np.max(np.abs(twin - sign * fp))),
                     "load avg": load})
    return rows


def window_batch(trials, repeats: int, quick: bool) -> list[dict]:
    """Windows per forward pass, 2048 against the default, on the whole of BROAD trial 09: the
    models resample their input to 50 Hz, so a 20 s excerpt made fewer windows than one large
    batch holds and measured no batching at all."""
    import torch
    tr = trials[-1]
    n = min(tr.n, 600) if quick else tr.n
    c = slice(0, n)
    tr = tr.replace(t=tr.t[c], gyr=tr.gyr[c], acc=tr.acc[c], mag=None, quat_ref=tr.quat_ref[c],
                    eval_mask=tr.eval_mask[c])
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    rows = []
    try:
        for name in ("modela", "modelb", "modelc"):
            old, new = get_estimator(name, batch_size=2048), get_estimator(name)
            t = compare({"2048": lambda: old.estimate(tr), "default": lambda: new.estimate(tr)},
                        repeats=max(1, repeats - 2))
            rows.append({"estimator": name, "samples": n, "batch 2048 samples/s": n / t["2048"]["median_s"],
                         f"batch {new.batch_size} samples/s": n / t["default"]["median_s"],
                         "speed-up": t["2048"]["median_s"] / t["default"]["median_s"],
                         "max |Δq|": float(np.max(np.abs(old.estimate(tr) - new.estimate(tr))))})
    finally:
        torch.set_num_threads(threads)
    return rows


def window_inference(trials, repeats: int, quick: bool) -> list[dict]:
    """Models A and C: estimate() before (benchmarks/baselines.py; A: grouped convolution and torch's
    Mish, C: channels-first convolutions) and now, in alternation in one process: wall and CPU time
    (a loaded machine's wall time includes waiting)."""
    return [row for name, before in (("modela", modela_before), ("modelc", modelc_before))
            for row in _inference_before_now(trials, repeats, quick, name, before)]


def _inference_before_now(trials, repeats: int, quick: bool, name: str, make_before) -> list[dict]:
    import resource
    import time

    import torch
    tr = trials[-1]
    n = min(tr.n, 600 if quick else 5714)
    c = slice(0, n)
    tr = tr.replace(t=tr.t[c], gyr=tr.gyr[c], acc=tr.acc[c], mag=None, quat_ref=tr.quat_ref[c],
                    eval_mask=tr.eval_mask[c])
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        now = get_estimator(name, device="cpu")
        cands = {"before": make_before(now), "now": now}
        wall: dict[str, list[float]] = {k: [] for k in cands}
        cpu: dict[str, list[float]] = {k: [] for k in cands}
        faults: dict[str, list[int]] = {k: [] for k in cands}
        out = {k: est.estimate(tr) for k, est in cands.items()}       # warm-up
        for _ in range(max(1, 2 * repeats - 1)):
            for k, est in cands.items():
                f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
                c0, t0 = time.process_time(), time.perf_counter()
                est.estimate(tr)
                wall[k].append(time.perf_counter() - t0)
                cpu[k].append(time.process_time() - c0)
                faults[k].append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
    finally:
        torch.set_num_threads(threads)
    med = {k: (float(np.median(wall[k])), float(np.median(cpu[k]))) for k in cands}
    rounds = sorted(b / a for a, b in zip(wall["now"], wall["before"], strict=True))
    return [{"estimator": name, "samples": n, "batch": now.batch_size, "runs": len(wall["now"]),
             "before samples/s (wall)": n / med["before"][0], "now samples/s (wall)": n / med["now"][0],
             "speed-up (wall)": med["before"][0] / med["now"][0],
             "speed-up (CPU)": med["before"][1] / med["now"][1],
             "speed-up (wall) per round, min-max": f"{rounds[0]:.2f}-{rounds[-1]:.2f}",
             "page faults before / now": f"{np.median(faults['before']):.0f} / {np.median(faults['now']):.0f}",
             "max |Δq|": float(np.max(np.abs(out["before"] - out["now"])))}]


_TUNE_ARGS = ["tune", "--estimators", "madgwick", "--datasets", "broad", "--grid", "beta=0.01:0.30:30"]

#: run in a new process: one 30-setting grid call per filter on BROAD 01-09, one thread (CPU time,
#: best of 5) and a digest of the output bits
_WIDE = """
import hashlib, json, sys, time
import numpy as np
import imubench
from imubench.core.parallel import LANES, run_chunks
from benchmarks.bench_speed import grid_inputs
trials = imubench.load_dataset("broad", data_root=sys.argv[1], trials="0[1-9]_*")
rows = []
for name in ("madgwick", "mahony"):
    est, gyr, acc, mag, dt, starts, prm, q0 = grid_inputs(trials, name)
    out = np.empty((len(gyr), 4, 30))
    call = lambda: run_chunks(lambda lo, hi: est.grid_kernel(gyr, acc, mag, dt, starts, q0, prm, out, lo, hi),
                              30, LANES, 1)
    call()
    ts = []
    for _ in range(5):
        c = time.thread_time()
        call()
        ts.append(time.thread_time() - c)
    rows.append({"filter": name, "M/s": 30 * len(gyr) / 1e6 / min(ts), "digest": hashlib.sha256(out).hexdigest()})
print(json.dumps(rows))
"""


def wide_vectors() -> list[dict]:
    """The grid kernels compiled for 512-bit vectors (LLVM's ``-prefer-256-bit`` tuning of this
    CPU turned off through ``NUMBA_CPU_FEATURES``) against the default, each in a new process
    with a kernel cache of its own: an opt-in a user can set, not imubench's default."""
    import json
    import subprocess
    import sys
    import tempfile

    import llvmlite.binding as llvm

    root = data_root()
    if root is None:
        return []
    features = llvm.get_host_cpu_features().flatten()
    if "+avx512f" not in features:
        return []
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        wide = {"NUMBA_CPU_FEATURES": f"{features},-prefer-256-bit", "NUMBA_CPU_NAME": llvm.get_host_cpu_name()}
        for label, extra in (("default (256-bit)", {}), ("512-bit", wide)):
            env = user_env(IMUBENCH_NUMBA_CACHE=f"{tmp}/{len(res)}", **extra)
            out = subprocess.run([sys.executable, "-c", _WIDE, str(root)], check=True, capture_output=True, cwd=REPO,
                                 text=True, env=env).stdout
            res[label] = json.loads(out.strip().splitlines()[-1])
    base, wide = res["default (256-bit)"], res["512-bit"]
    return [{"filter": b["filter"], "default M/s (cpu)": b["M/s"], "512-bit M/s (cpu)": w["M/s"],
             "512-bit / default": w["M/s"] / b["M/s"], "bit-identical": b["digest"] == w["digest"]}
            for b, w in zip(base, wide, strict=True)]


def wide_note(rows: list[dict]) -> str:
    """The note on the 512-bit table (``rows``: :func:`wide_vectors`), or why it is empty (a CPU
    without AVX-512, no BROAD data, or a quick run)."""
    import llvmlite.binding as llvm

    cpu = llvm.get_host_cpu_name()
    if rows:
        return (f"512-bit vectors: this CPU (LLVM name {cpu}) supports AVX-512, but LLVM's tuning for it prefers "
                "256-bit vectors; NUMBA_CPU_FEATURES with '-prefer-256-bit' (a process-wide numba setting, so "
                "imubench leaves it to the user) lets the grid loop use 8 lanes. Same bits (column 'bit-identical').")
    return (f"512-bit vectors: not measured (this CPU, LLVM name {cpu}, has no AVX-512, the BROAD data is "
            "absent, or the run is quick). On a Skylake-SP machine (2026-12-15) the opt-in NUMBA_CPU_FEATURES "
            "'-prefer-256-bit' gave Mahony 1.37x and Madgwick 0.87x on one thread, same bits.")


#: run in a new process: the phases of `imubench tune` (what the CLI does, timed step by step)
_PHASES = """
import json, sys, time
T = lambda: (time.perf_counter(), time.process_time())
m = [T()]
import imubench.cli.tune
m.append(T())
import imubench
trials = imubench.load_dataset("broad", data_root=sys.argv[1])
m.append(T())
from imubench.estimators.classical._common import tilt_q0
tilt_q0(0.0, 0.0, 1.0)
m.append(T())
import imubench.tuning.search as S
from imubench.estimators.base import Estimator
spent = {"kernel": 0.0, "metric": 0.0}
def timed(fn, key):  # CPU time of the calling thread: trials run on two threads at once
    def run(*a, **k):
        t = time.thread_time()
        try:
            return fn(*a, **k)
        finally:
            spent[key] += time.thread_time() - t
    return run
Estimator.estimate_grid = timed(Estimator.estimate_grid, "kernel")
S._errors = timed(S._errors, "metric")
S.grid_search("madgwick", trials, {"beta": [0.01 + 0.01 * i for i in range(30)]})
m.append(T())
names = ["imports (cli, tune, numpy, numba)", "loading 24 BROAD trials (decoded-trial cache)",
         "numba start-up (first cached kernel)", "grid search"]
rows = [{"phase": n, "wall s": b[0] - a[0], "cpu s": b[1] - a[1]} for n, a, b in zip(names, m[:-1], m[1:])]
rows += [{"phase": "  of which grid kernels (estimate_grid, CPU of both threads)", "wall s": None,
          "cpu s": spent["kernel"]},
         {"phase": "  of which metric pass (CPU of both threads)", "wall s": None, "cpu s": spent["metric"]}]
print(json.dumps(rows))
"""


def tune_wall(repeats: int) -> tuple[list[dict], list[dict]]:
    """`imubench tune` as a user runs it (a new process: imports, data loading, numba's on-disk
    cache), 1 and 2 grid threads in alternation; and the phases of one run (median per phase)."""
    import json
    import subprocess
    import sys

    root = data_root()
    if root is None:
        return [], []
    cmd = [sys.executable, "-c", "from imubench.cli import main; main()", *_TUNE_ARGS, "--data-root", str(root)]
    env = {k: user_env(IMUBENCH_THREADS=k) for k in ("1", "2")}
    subprocess.run(cmd, check=True, capture_output=True, env=env["2"])          # warm numba's cache
    walls: dict[str, list[float]] = {"1": [], "2": []}
    phases = []
    for _ in range(repeats):
        for k in ("1", "2"):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, env=env[k])
            walls[k].append(time.perf_counter() - t0)
        out = subprocess.run([sys.executable, "-c", _PHASES, str(root)], check=True, capture_output=True,
                             text=True, env=env["2"]).stdout
        phases.append(json.loads(out.strip().splitlines()[-1]))
    rows = [{"command": "imubench " + " ".join(_TUNE_ARGS), "grid threads": int(k), "runs": len(v),
             "median wall s": statistics.median(v), "min wall s": min(v)} for k, v in walls.items()]
    med = lambda i, k: (statistics.median(p[i][k] for p in phases)  # noqa: E731
                        if phases[0][i][k] is not None else None)
    breakdown = [{"phase": r["phase"], "median wall s": med(i, "wall s"), "median cpu s": med(i, "cpu s")}
                 for i, r in enumerate(phases[0])]
    return rows, breakdown


def _load() -> str:
    """The 1-, 5- and 15-minute load averages (the machine state the numbers were taken in)."""
    import os
    return ", ".join(f"{x:.1f}" for x in os.getloadavg())


def run(quick: bool = False) -> dict:
    trials, src = _trials(quick)
    repeats = 1 if quick else 5
    load_before = _load()
    tables = {
        f"estimate() against its raw kernel, {src} (sum over the trials)": estimate_overhead(trials, repeats),
        f"Parameter grids, 30 settings: scalar loop over settings, previous lock-step kernel and today's on 1 "
        f"and 2 threads, {src} in one call (M filter updates/s)": grid_kernels(trials, repeats),
        f"Metric pass of a 30-setting grid (inclination, total_aligned) on the lock-step output, {src} "
        f"(M sample-settings/s)": metric_pass(trials, repeats),
        f"EKF twin: scalar steps against the previous array and dense kernels (benchmarks/baselines.py), {src}, "
        "one thread": ekf(trials, repeats),
        "Models A/B/C: windows per forward pass, the whole of BROAD trial 09 (stride 2, one torch thread)":
            window_batch(trials, repeats, quick),
        "Models A and C: inference before and now (stride 2, one torch thread)": window_inference(trials, repeats,
                                                                                                  quick),
    }
    wide = [] if quick else wide_vectors()
    if not quick:
        wall, phases = tune_wall(repeats)
        tables["`imubench tune`, 30 β × 24 BROAD trials, new process, warm numba cache"] = wall
        tables["`imubench tune`: where the time goes (2 grid threads, one new process per run, medians)"] = phases
        tables["Grid kernels compiled for 512-bit vectors (opt-in, not the default), BROAD trials 01–09, 30 "
               "settings, one thread (M filter updates/s)"] = wide
    notes = [
        "C-contiguous trials: the Trial schema copies every array to C order once, at construction; before, "
        "BROAD's MAT/HDF5 arrays were Fortran-ordered and estimate() copied them on every call ('previous').",
        "initial attitude in compiled scalar code (tilt bit-identical, TRIAD to 2 ulp) instead of ~15 numpy calls.",
        "lock-step grid kernels: all settings stepped together, settings innermost, error_model='numpy' "
        "(no zero-division branch), the per-setting gradient threshold as a select; one inlined step function "
        "shared with the scalar kernel, so the output is bit-identical (column 'bit-identical'). Today's kernel "
        "pads its state to whole AVX2 vectors (4 settings; before, 30 settings ran 28 in vectors and 2 in a scalar "
        "remainder loop that cost as much as 2 vector steps) and releases the GIL, so threads run chunks of "
        "settings that start on whole vectors: the same bits on any number of threads (tested).",
        "metric pass: today's walks the kernel's (N, 4, P) output in place with the settings innermost, padded to "
        "whole vectors, with a polynomial atan2 (selects only, within 2 ulp of libm, tested) where the previous "
        "pass reordered the output and called libm's scalar atan2 twice per sample and setting; chunks of "
        "settings run on threads. Its results differ from the previous pass's by the 'max |Δ| deg' column "
        "(rounding) and never with the thread count or a setting's place in the grid (tested).",
        "`imubench tune` runs with Python's bytecode cache on, as a user's does (benchmarks.common.user_env); it "
        "no longer imports pandas (the report and runner packages load their modules on first use), and loading "
        "validates each array in one pass where it is fine (imubench.core.checks; bit-identical trials).",
        "`imubench tune`: the defaults are one more setting of the grid call (one kernel and one metric pass per "
        "trial, no scalar-kernel load), the kernels see read-only inputs only (one compiled signature each: "
        "before, 6D calls passed a writable empty magnetometer, 9D the trial's read-only one, so the same kernel "
        "was compiled and loaded twice), BROAD's trials.json is read once per load instead of once per trial "
        "and the reference quaternions are normalised in one pass (identical trials).",
        "`imubench tune` runs whole trials on the grid threads, the largest first, each trial's 31 settings in one "
        "chunk (imubench.core.parallel.map_threads; estimators whose kernels release the GIL, "
        "Estimator.grid_threads_safe), where before each trial's settings were split 16 + 15 over the two threads: "
        "the vector loops over settings stay twice as long (measured apart on BROAD 01-03, one thread: grid kernel "
        "8.5 ns per update at 32 settings against 10.1 at 16; metric pass 10.3 ns per sample and setting against "
        "16.7). Grid search, same process, after a warm-up: 0.54-0.79 s -> 0.44-0.50 s (2026-12-24, same bits, "
        "tested for 1, 2 and 3 threads).",
        "`imubench tune`'s metric pass computes each sample's error quaternion once for all the metrics asked for "
        "and lets multiplies and adds fuse (fastmath 'contract' only: FMA): 1.29x on one thread (BROAD 01-09, "
        "0.182 -> 0.141 s, measured apart), values within 5.3e-15 deg of before (the 'max |Δ| deg' column of the "
        "metric-pass table compares with the previous pass).",
        "`imubench tune` loads its trials through the decoded-trial cache (imubench.datasets.trialcache; the "
        "first, untimed run fills it), whose entries a load now maps instead of reading: the trials' arrays are "
        "views of the page cache (24 BROAD trials, 146 MB: 0.09 s and 35 k page faults read, 4 ms and 0.7 k "
        "mapped; with the key checks, the loading phase above), against 1.6 s of HDF5/MAT decoding and "
        "validation without the cache. What is left is mostly fixed: numba's start-up (in a new interpreter, "
        "importing numba and calling one trivial cached function cost 0.40-0.70 s and 0.46-0.90 s here), then "
        "the grid kernels and the metric pass, which read and write the (N, 4, 30) output (2.5 GB for 24 trials).",
        "`imubench tune` raises glibc's mmap and trim thresholds (imubench.training.memory.tune_malloc), so each "
        "trial's ~100 MB (N, 4, P) grid block reuses freed memory instead of faulting in new pages (measured "
        "apart, under load: minor faults 79k -> 60k, system time 1.00 -> 0.78 s; same output, tested).",
        "`imubench tune` ends without the interpreter's teardown once its files are written (its idle grid "
        "threads stopped first, imubench.core.parallel.close_pools; imubench.cli.common.fast_exit): 2.26-2.71 s "
        "-> 1.80-2.03 s wall here (2026-12-24, measured apart, same output; tested with a plugin whose "
        "finaliser would run at teardown). What is left is the sum of the phases above: of numba's start-up, "
        "about 0.23 s is numba importing scipy.linalg for its BLAS check (numba.np.arraymath, when its CPU "
        "target loads), which nothing else in `tune` imports; smaller grid blocks that stay in the 32 MB L3 "
        "cache were measured slower (256 MB: 0.72 s, 32 MB: 0.83 s, 16 MB: 1.20 s, 4 MB: 3.50 s for the grid "
        "search: fewer settings per vector loop, more calls), so the (N, 4, P) traffic is not what bounds it.",
        wide_note(wide),
        "EKF: the state (q, b and the 28 distinct covariance entries) is one tuple of 35 floats that straight-line "
        "steps generated by tools/gen_ekf_steps.py pass along, so numba keeps it in registers and stack slots: no "
        "arrays, no aliasing between P and its scratch matrices, no compiled calls that pass 14 arrays (each with "
        "its reference count), no loops; the hot loop's LLVM IR calls only sqrt and atan2 (cos/sin for steps "
        "beyond 0.25 rad). Measured once apart (CPU time, load 10-11): inlining the array kernel's two update "
        "helpers alone gives 1.45x (6D) / 1.39x (9D); the scalar state the rest, to 2.1x / 2.2x (the predict "
        "step's products are still the array kernel's, term by term). Filterpy twin to 1e-9 (tests); 'CPU time' "
        "columns: the thread's own CPU time, i.e. one core of its own on a machine that is shared.",
        "EKF covariance update, multiplied out: the Joseph form (I - KH) P (I - KH)^T + K R K^T equals "
        "P - K C^T + (K S - C) K^T (C = P H^T, S = H C + R) for any gain K, so the twin computes that: the "
        "accelerometer update needs 474 multiplications instead of 735 and the heading update 143 instead of "
        "460: against the array kernel in the same run, the product form gave 1.75-1.79x (6D) and 1.44-1.46x (9D), "
        "the multiplied-out form 2.06x and 2.28-2.39x (CPU time, 2026-12-23, two runs each, a training on the "
        "other core): 1.16x and 1.6x from this lever. It is not the short form P - K C^T, which is "
        "the same only for the exact optimal gain: the term (K S - C) K^T is the gain's rounding error, and the "
        "Joseph form's property that an error dK of the gain moves P by dK S dK^T only (no first-order, "
        "non-symmetric change) is kept (tests/estimators/test_ekf_steps.py feeds an arbitrary K). It rounds "
        "differently from the array kernel: column 'bit-identical to array' is False, 'max |Δq| vs dense' and "
        "the filterpy column give the difference.",
        "window models: 256 windows per forward pass instead of 2048 (the large batch's activations cost "
        "~10^5 minor page faults per call); identical output.",
        "Model A: its per-axis branch runs axis by axis without gradient (six single-channel convolutions, each "
        "with its Mish and pooling, instead of one grouped convolution whose (B, 6F, N) output is 6x Model C's "
        "first layer) and Mish in three in-place passes (exp, log1p, tanh) instead of torch's fused kernel, "
        "2x slower on the Skylake-SP machine where it was measured; output within float32 rounding (max |Δq|); "
        "training keeps the grouped convolution and torch's Mish (bit-identical weights).",
        "Model C: torch's fused Mish takes about 40% of its inference (0.99 of 2.5 s on BROAD trial 09, profiled); "
        "Mish in three passes (exp, log1p, tanh), as Model A uses, gives 95% of the activations bit-equal and "
        "the rest within 2 ulp, but moves Model C's quaternions by up to 6.9e-6 (synthetic trial near 90 deg of "
        "pitch), beyond the 1e-6 bound: not taken.",
        "Model C: its five convolutions run channels-last without gradient (imubench.estimators.learned.networks."
        "ChannelsLastConv1d: a 2-D convolution over (B, C, 1, N) in channels-last memory, for which oneDNN has "
        "faster kernels at these channel counts: 6.9x for the 3-channel first layers, 2.1-2.6x for the others, "
        "measured alone); training keeps torch's Conv1d (bit-identical weights). The sums run in another order: "
        "max |Δq| 4e-7 on BROAD trial 09 (both the 2 s-window and the 1 s-window weights); over all 37 local "
        "BROAD and synthetic trials 41 samples exceed 1e-6 with the 2 s-window weights (at most 2.7e-6, all at "
        "86-89.4 deg of pitch, where the yaw-free head amplifies rounding) and 48 with the 1 s-window weights "
        "shipped since 2026-12-23 (at most 3.2e-6, at 81.6-89.7 deg). There the previous path is itself "
        "0.9-4.8e-6 from a float64 evaluation of the same network and the new one 1.2-5.8e-6 (2 s weights, "
        "2026-12-23): float32 rounding, not another model.",
        "all ratios: medians of runs in alternation in one process; '(cpu)' columns are the calling thread's CPU "
        "time (what a one-thread candidate costs whoever else holds the core), '(wall)' columns wall time. "
        f"Machine state: load average {load_before} (1, 5, 15 min) before and {_load()} after this benchmark "
        "on 2 cores: a load above 1 during a one-thread measurement, or above 2 during a two-thread one, means "
        "other processes shared the cores (compare the (cpu) columns and the ratios then).",
    ]
    return {"title": TITLE, "description": describe(__doc__), "tables": tables, "notes": notes}
