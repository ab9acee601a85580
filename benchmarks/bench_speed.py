"""Speed where users wait (issue 17): estimate() against its raw kernel, the lock-step grid kernels
against the scalar loop over settings, the metric pass of a grid, the EKF against its previous
array and dense kernels, the window models' batch size and Model A's inference; each lever against
the code path it replaced."""
from __future__ import annotations

import os
import statistics
import time

import numpy as np

import imubench
from imubench.core import fastmetrics as FM
from imubench.estimators import get_estimator
from imubench.estimators.classical._common import initial_attitude, sample_periods

from .baselines import ekf_kernel_arrays, ekf_kernel_dense, modela_before
from .common import compare, data_root

TITLE = "Speed levers: estimate() overhead, grid kernels, metric pass, EKF, window-model batch"

FILTERS = ("madgwick", "madgwick9d", "mahony", "mahony9d", "ekf", "ekf9d")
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


def grid_kernels(trials, repeats: int, n_set: int = 30) -> list[dict]:
    rows = []
    gyr = np.concatenate([t.gyr for t in trials])
    acc = np.concatenate([t.acc for t in trials])
    mag9 = np.concatenate([t.mag for t in trials])
    n = len(gyr)
    dt = np.concatenate([sample_periods(t.sensors()) for t in trials])
    starts = np.concatenate([[0], np.cumsum([t.n for t in trials])]).astype(np.int64)
    for name, axis in GRID_AXIS.items():
        est = get_estimator(name)
        mag = mag9 if est.use_mag else np.zeros((0, 3))
        settings = [{axis: v} for v in np.linspace(0.01, 0.3 if axis == "beta" else 3.0, n_set)]
        prm = np.array([est.kernel_row({**est.get_params(), **s}) for s in settings])
        q0 = np.stack([np.stack([initial_attitude(t.sensors(), est.use_mag) for t in trials])] * n_set)
        aos, soa = np.empty((n_set, n, 4)), np.empty((n, 4, n_set))
        t = compare({"scalar": lambda: est.kernel(gyr, acc, mag, dt, starts, q0, prm, aos),
                     "lock-step": lambda: est.grid_kernel(gyr, acc, mag, dt, starts, q0, prm, soa)}, repeats=repeats)
        same = bool(np.array_equal(aos.view(np.int64), np.ascontiguousarray(soa.transpose(2, 0, 1)).view(np.int64)))
        upd = n_set * n
        rows.append({"filter": name, "settings": n_set, "samples": n,
                     "scalar loop M updates/s": upd / t["scalar"]["median_s"] / 1e6,
                     "lock-step M updates/s": upd / t["lock-step"]["median_s"] / 1e6,
                     "speed-up": t["scalar"]["median_s"] / t["lock-step"]["median_s"], "bit-identical": same})
    return rows


def metric_pass(trials, repeats: int, n_set: int = 30) -> list[dict]:
    est = get_estimator("madgwick")
    metrics = ("inclination", "total_aligned")
    want = np.array([m in metrics for m in FM.FAST_METRICS])
    rows = []
    for tr in trials[:3]:
        view = est.estimate_grid([tr], [{"beta": b} for b in np.linspace(0.01, 0.3, n_set)])[0]
        mask = np.ascontiguousarray(tr.eval_mask & np.all(np.isfinite(tr.quat_ref), axis=1))
        ref = np.where(mask[:, None], tr.quat_ref, 0.0)

        def previous():
            out, off = np.empty((n_set, 5)), np.empty(n_set)
            FM._grid_metrics(np.ascontiguousarray(view), ref, mask, want, out, off)
            return out
        t = compare({"previous": previous, "now": lambda: FM.grid_metrics(view, tr.quat_ref, tr.eval_mask, metrics)},
                    repeats=repeats)
        same = bool(np.array_equal(previous(), FM.grid_metrics(view, tr.quat_ref, tr.eval_mask, metrics),
                                   equal_nan=True))
        rows.append({"trial": tr.name, "settings": n_set, "samples": tr.n,
                     "numpy copy + pass s": t["previous"]["median_s"],
                     "compiled reorder + pass s": t["now"]["median_s"],
                     "speed-up": t["previous"]["median_s"] / t["now"]["median_s"], "identical": same})
    return rows


def _timed_alternation(candidates: dict, repeats: int) -> dict[str, dict[str, float]]:
    """Medians of wall and CPU time (s) of the candidates run in alternation after one warm-up
    round: on a shared machine the CPU time of this thread is what one core of its own would take."""
    for fn in candidates.values():
        fn()
    wall: dict[str, list[float]] = {k: [] for k in candidates}
    cpu: dict[str, list[float]] = {k: [] for k in candidates}
    for _ in range(repeats):
        for name, fn in candidates.items():
            c0, t0 = time.thread_time(), time.perf_counter()
            fn()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.thread_time() - c0)
    return {k: {"wall": statistics.median(wall[k]), "cpu": statistics.median(cpu[k])} for k in candidates}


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
        t = _timed_alternation({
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
    import torch
    tr = trials[-1]
    n = min(tr.n, 600 if quick else 5714)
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


def modela_inference(trials, repeats: int, quick: bool) -> list[dict]:
    """Model A's estimate() before (benchmarks/baselines.py: grouped convolution, torch's Mish) and now,
    in alternation in one process: wall and CPU time (a loaded machine's wall time includes waiting)."""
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
        now = get_estimator("modela", device="cpu")
        cands = {"before": modela_before(now), "now": now}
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
    return [{"estimator": "modela", "samples": n, "batch": now.batch_size, "runs": len(wall["now"]),
             "before samples/s (wall)": n / med["before"][0], "now samples/s (wall)": n / med["now"][0],
             "speed-up (wall)": med["before"][0] / med["now"][0],
             "speed-up (CPU)": med["before"][1] / med["now"][1],
             "speed-up (wall) per round, min-max": f"{rounds[0]:.2f}-{rounds[-1]:.2f}",
             "page faults before / now": f"{np.median(faults['before']):.0f} / {np.median(faults['now']):.0f}",
             "max |Δq|": float(np.max(np.abs(out["before"] - out["now"])))}]


def tune_wall(repeats: int) -> list[dict]:
    """`imubench tune` as a user runs it (a new process: imports, data loading, numba's on-disk cache)."""
    import subprocess
    import sys
    import time

    root = data_root()
    if root is None:
        return []
    cmd = [sys.executable, "-c", "from imubench.cli import main; main()", "tune", "--estimator", "madgwick",
           "--datasets", "broad",
           "--grid", "beta=0.01:0.30:30", "--data-root", str(root)]
    subprocess.run(cmd, check=True, capture_output=True)          # warm numba's cache
    walls = []
    for _ in range(max(1, repeats - 2)):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        walls.append(time.perf_counter() - t0)
    return [{"command": "imubench tune --estimator madgwick --datasets broad --grid beta=0.01:0.30:30",
             "runs": len(walls), "median wall s": float(np.median(walls)), "min wall s": min(walls)}]


def run(quick: bool = False) -> dict:
    trials, src = _trials(quick)
    repeats = 1 if quick else 5
    tables = {
        f"estimate() against its raw kernel, {src} (sum over the trials)": estimate_overhead(trials, repeats),
        f"Parameter grids: lock-step kernel against the scalar loop over settings, {src} in one call":
            grid_kernels(trials, repeats),
        "Metric pass of a 30-setting grid (inclination, total_aligned) on a lock-step kernel's output":
            metric_pass(trials, repeats),
        f"EKF twin: scalar steps against the previous array and dense kernels (benchmarks/baselines.py), {src}, "
        "one thread": ekf(trials, repeats),
        "Models A/B/C: windows per forward pass (stride 2, one torch thread)": window_batch(trials, repeats, quick),
        "Model A: inference before and now (stride 2, one torch thread)": modela_inference(trials, repeats, quick),
    }
    if not quick:
        tables["`imubench tune`, 30 β × 24 BROAD trials, new process, warm numba cache"] = tune_wall(repeats)
    notes = [
        "C-contiguous trials: the Trial schema copies every array to C order once, at construction; before, "
        "BROAD's MAT/HDF5 arrays were Fortran-ordered and estimate() copied them on every call ('previous').",
        "initial attitude in compiled scalar code (tilt bit-identical, TRIAD to 2 ulp) instead of ~15 numpy calls.",
        "lock-step grid kernels: all settings stepped together, settings innermost, error_model='numpy' "
        "(no zero-division branch), the per-setting gradient threshold as a select; one inlined step function "
        "shared with the scalar kernel, so the output is bit-identical (column 'bit-identical').",
        "metric pass: a grid kernel's (N, 4, P) output is reordered by a compiled copy (numpy's copy of the "
        "transposed view is several times slower); the per-setting pass is unchanged (same bits).",
        "EKF: the state (q, b and the 28 distinct covariance entries) is one tuple of 35 floats that straight-line "
        "steps generated by tools/gen_ekf_steps.py pass along, so numba keeps it in registers and stack slots: no "
        "arrays, no aliasing between P and its scratch matrices, no compiled calls that pass 14 arrays (each with "
        "its reference count), no loops; the hot loop's LLVM IR calls only sqrt and atan2 (cos/sin for steps "
        "beyond 0.25 rad). Measured once apart (CPU time, load 10-11): inlining the array kernel's two update "
        "helpers alone gives 1.45x (6D) / 1.39x (9D); the scalar state the rest, to 2.1x / 2.2x. Same products "
        "in the same order as the array kernel, so the output is bit-identical ('bit-identical to array'); "
        "filterpy twin to 1e-9 (tests). 'CPU time' columns: the thread's own CPU time, i.e. one core of its own "
        "on a machine that is shared.",
        "window models: 256 windows per forward pass instead of 2048 (the large batch's activations cost "
        "~10^5 minor page faults per call); identical output.",
        "Model A: its per-axis branch runs axis by axis without gradient (six single-channel convolutions, each "
        "with its Mish and pooling, instead of one grouped convolution whose (B, 6F, N) output is 6x Model C's "
        "first layer) and Mish in three in-place passes (exp, log1p, tanh) instead of torch's fused kernel, "
        "2x slower on this CPU; output within float32 rounding (max |Δq|); training keeps the grouped "
        "convolution and torch's Mish (bit-identical weights).",
        "all ratios: medians of runs in alternation in one process; the machine was heavily loaded "
        "(load average 7-14 on 2 cores) when these numbers were taken, so absolute rates are far below an idle "
        "machine's and the ratios are noisy.",
    ]
    return {"title": TITLE, "description": __doc__.strip().splitlines()[0], "tables": tables, "notes": notes}
