"""Classical filters: samples per second of imubench's numba kernels against ``ahrs`` (pure
Python, same algorithms) and ``vqf`` (C++), measured in one process, in alternation; batched
parameter grids; the full BROAD Madgwick β grid (30 values × the local trials) end to end."""
from __future__ import annotations

import time

import numpy as np

from imubench.estimators import get_estimator

from .common import compare, data_root, describe

TITLE = "Classical filters: throughput against ahrs and vqf"
#: imubench estimator -> the ahrs class of the same algorithm
AHRS_COUNTERPART = {"cf": "Complementary", "madgwick": "Madgwick", "mahony": "Mahony", "ekf": "EKF"}


def _inputs(quick: bool):
    """Sensor data (gyr rad/s, acc m/s², mag µT, fs Hz): BROAD trials when present, else synthetic."""
    root = data_root()
    if root is not None and not quick:
        import imubench
        trials = imubench.load_dataset("broad", data_root=root, trials="0[1-9]_*")
        src = f"BROAD trials 01–09 ({sum(t.n for t in trials)} samples at 285.7 Hz)"
    else:
        from imubench.datasets.synthetic import SEED, SPECS, generate_trial
        trials = [generate_trial(SPECS[i], SEED + i) for i in (2, 8)]
        src = "synthetic trials (no real data found)"
    gyr = np.ascontiguousarray(np.concatenate([t.gyr for t in trials]))
    acc = np.ascontiguousarray(np.concatenate([t.acc for t in trials]))
    mag = np.ascontiguousarray(np.concatenate([t.mag for t in trials]))
    return gyr, acc, mag, float(trials[0].fs), trials, src


def _trial(gyr, acc, mag, fs, n):
    from imubench.core.trial import Trial
    n = min(n, len(gyr))
    return Trial(dataset="bench", name=f"n{n}", t=np.arange(n) / fs, fs=fs, gyr=gyr[:n], acc=acc[:n], mag=mag[:n],
                 quat_ref=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))


def _ahrs_runner(kind: str, gyr, acc, mag, fs):
    import ahrs.filters as F

    cls = getattr(F, kind)
    return lambda: cls(gyr=gyr, acc=acc, mag=mag, frequency=fs)


def numpy_loop_madgwick(gyr, acc, dt, beta=0.1):
    """Madgwick 6D written the plain way: a Python loop over samples with numpy vector maths
    (what a reader of the paper would write first) — the floor the compiled kernel is measured
    against. Same equations as the textbook filter (Madgwick 2010, eqs. 25, 33, 42–44)."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    out = np.empty((len(gyr), 4))
    for k in range(len(gyr)):
        w, x, y, z = q
        g = gyr[k]
        qdot = 0.5 * np.array([-x * g[0] - y * g[1] - z * g[2], w * g[0] + y * g[2] - z * g[1],
                               w * g[1] - x * g[2] + z * g[0], w * g[2] + x * g[1] - y * g[0]])
        a = acc[k] / np.linalg.norm(acc[k])
        f = np.array([2 * (x * z - w * y) - a[0], 2 * (w * x + y * z) - a[1], 2 * (0.5 - x * x - y * y) - a[2]])
        J = np.array([[-2 * y, 2 * z, -2 * w, 2 * x], [2 * x, 2 * w, 2 * z, 2 * y], [0, -4 * x, -4 * y, 0]])
        step = J.T @ f
        qdot = qdot - beta * step / np.linalg.norm(step)
        q = q + qdot * dt
        q = q / np.linalg.norm(q)
        out[k] = q
    return out


def _vqf_runner(gyr, acc, mag, fs):
    from vqf import VQF
    return lambda: VQF(1.0 / fs).updateBatch(gyr, acc, mag)


def run(quick: bool = False) -> dict:
    gyr, acc, mag, fs, trials, src = _inputs(quick)
    repeats = 1 if quick else 5
    n_fast = 5_000 if quick else 1_000_000           # our kernels and vqf
    n_slow = 200 if quick else 20_000                # pure-Python references
    warmup = 0 if quick else 1                       # quick: a smoke run, no timing claims
    reps = int(np.ceil(n_fast / len(gyr)))
    big = [np.ascontiguousarray(np.tile(a, (reps, 1))[:n_fast]) for a in (gyr, acc, mag)]
    fast_trial = _trial(*big, fs, n_fast)
    slow = [a[:n_slow] for a in (gyr, acc, mag)]

    rows, notes = [], []
    for base in ("cf", "madgwick", "mahony", "ekf"):
        for dim in ("6D", "9D"):
            name = base if dim == "6D" else f"{base}9d"
            est = get_estimator(name)
            m = None if dim == "6D" else slow[2]
            cands = {
                "imubench": lambda e=est: e.estimate(fast_trial),
                "vqf": _vqf_runner(big[0], big[1], None if dim == "6D" else big[2], fs),
            }
            ahrs_ok = not (base == "cf" and dim == "9D")  # ahrs' Complementary 9D: same defect, skip
            if ahrs_ok:
                cands["ahrs"] = _ahrs_runner(AHRS_COUNTERPART[base], slow[0], slow[1], m, fs)
            if name == "madgwick":
                cands["numpy loop"] = lambda: numpy_loop_madgwick(slow[0], slow[1], 1.0 / fs)
            t = compare(cands, repeats=repeats, warmup=warmup)
            ours = n_fast / t["imubench"]["median_s"]
            vq = n_fast / t["vqf"]["median_s"]
            row = {"filter": name, "imubench M/s": ours / 1e6, "vqf (C++) M/s": vq / 1e6, "× vqf": ours / vq}
            if ahrs_ok:
                ah = n_slow / t["ahrs"]["median_s"]
                row.update({"ahrs k/s": ah / 1e3, "ahrs class": AHRS_COUNTERPART[base], "× ahrs": ours / ah})
            if "numpy loop" in t:
                nl = n_slow / t["numpy loop"]["median_s"]
                row.update({"numpy loop k/s": nl / 1e3, "× numpy loop": ours / nl})
            rows.append(row)
    # VQF: imubench's wrapper (conventions, initialisation) against calling the vqf package directly
    for name in ("vqf", "vqf9d"):
        est = get_estimator(name)
        cands = {"imubench": lambda e=est: e.estimate(fast_trial),
                 "vqf": _vqf_runner(big[0], big[1], big[2] if name == "vqf9d" else None, fs)}
        t = compare(cands, repeats=repeats, warmup=warmup)
        ours, vq = n_fast / t["imubench"]["median_s"], n_fast / t["vqf"]["median_s"]
        rows.append({"filter": name, "imubench M/s": ours / 1e6, "vqf (C++) M/s": vq / 1e6, "× vqf": ours / vq})
    # the EKF's filterpy path (same equations as the twin)
    n_fp = 100 if quick else 5_000
    fp_trial = _trial(*[a[:n_fp] for a in (gyr, acc, mag)], fs, n_fp)
    for name in ("ekf", "ekf9d"):
        twin, fp = get_estimator(name), get_estimator(name, backend="filterpy")
        t = compare({"twin": lambda e=twin: e.estimate(fast_trial), "filterpy": lambda e=fp: e.estimate(fp_trial)},
                    repeats=1 if quick else 3, warmup=warmup)
        tw, f = n_fast / t["twin"]["median_s"], n_fp / t["filterpy"]["median_s"]
        rows.append({"filter": f"{name} backend=filterpy", "imubench M/s": f / 1e6, "× twin": f / tw})

    # batched grid: 30 settings in one kernel call vs 30 calls
    grid_rows = []
    for n_grid in ((200, 1_000) if quick else (2_000, 200_000)):
        gtrial = _trial(*[a[:n_grid] for a in big], fs, n_grid)
        for name, axis in (("madgwick9d", "beta"), ("mahony9d", "kp"), ("ekf", "acc_noise")):
            est = get_estimator(name)
            settings = [{axis: v} for v in np.linspace(0.05, 1.5, 30)]
            t = compare({"one call": lambda e=est, g=gtrial, st=settings: e.estimate_grid([g], st),
                         "30 calls": lambda e=est, g=gtrial, st=settings: [e.clone(**x).estimate(g) for x in st]},
                        repeats=1 if quick else 3, warmup=warmup)
            upd = 30 * n_grid
            grid_rows.append({"filter": name, "settings": 30, "samples": n_grid,
                              "one call M updates/s": upd / t["one call"]["median_s"] / 1e6,
                              "30 calls M updates/s": upd / t["30 calls"]["median_s"] / 1e6})

    tables = {f"Throughput on {src}, one core (imubench on {n_fast} samples, ahrs on {n_slow}, "
              f"filterpy on {n_fp})": rows, "Parameter grids in one call": grid_rows}
    root = data_root()
    if root is not None and not quick:
        from imubench.tuning.api import tune
        t0 = time.perf_counter()
        res = tune("madgwick", ["broad"], ["beta=0.01:0.30:30"], data_root=str(root))
        wall = time.perf_counter() - t0
        tables["`imubench tune` on BROAD (Python API, data loading included)"] = [{
            "estimator": "madgwick", "grid": "beta=0.01:0.30:30", "trials": len(res.trials), "wall s": wall,
            "search s": res.elapsed_s, "TAGP beta": res.best_params()["beta"]}]
    notes.append("ratios are medians of runs in alternation in one process; ahrs runs its own per-sample Python loop")
    notes.append("ahrs.filters.EKF is ahrs' own EKF (a different filter), listed as the Python EKF of that library")
    return {"title": TITLE, "description": describe(__doc__), "tables": tables, "notes": notes}
