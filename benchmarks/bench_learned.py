"""Learned estimators on the CPU: batched throughput (windows/s, samples/s) of Models A, B, C, the
GRU and the pretrained RIANN (against riann's own `predict_sequence`), and the per-sample latency
a real-time user would see: compute time for one new output plus the model's look-ahead."""
from __future__ import annotations

import time

import numpy as np

import imubench
from imubench.core.trial import Trial
from imubench.estimators.learned.windows import resample_signal

from .common import compare, data_root

TITLE = "Learned estimators: inference throughput and real-time latency (CPU)"


def _trial(quick: bool) -> tuple[Trial, str]:
    root = data_root()
    if root is not None and not quick:
        tr = imubench.load_dataset("broad", data_root=root, trials="09_*")[0]
        n = min(tr.n, int(20 * tr.fs))  # 20 s: Model A runs ~150 windows/s on one core
        src = f"BROAD trial 09, first {n} samples at {tr.fs:.1f} Hz"
    else:
        tr = imubench.load_dataset("synthetic", trials="slow_rotation_100hz")[0]
        n = 300 if quick else tr.n
        src = f"synthetic slow_rotation_100hz, {n} samples"
    cut = slice(0, n)
    return tr.replace(t=tr.t[cut], gyr=tr.gyr[cut], acc=tr.acc[cut], mag=None if tr.mag is None else tr.mag[cut],
                      quat_ref=tr.quat_ref[cut], eval_mask=tr.eval_mask[cut]), src


def _one_output_s(est, tr: Trial, name: str, repeats: int) -> float:
    """Compute time of one new output in a streaming deployment (median over repeats)."""
    times = []
    if name in ("modela", "modelb", "modelc"):
        window = est.metadata.get("config", {}).get("window", 100)
        w = tr.replace(t=tr.t[:window], gyr=tr.gyr[:window], acc=tr.acc[:window], mag=None,
                       quat_ref=tr.quat_ref[:window], eval_mask=tr.eval_mask[:window])
        one = est.clone(stride=window)  # a single window forward
        one.estimate(w)
        for _ in range(repeats):
            t0 = time.perf_counter()
            one.estimate(w)
            times.append(time.perf_counter() - t0)
    elif name == "gru":
        stream = est.stream()
        stream.update(tr.acc[:10], tr.gyr[:10], 1.0 / tr.fs)
        for k in range(repeats):
            t0 = time.perf_counter()
            stream.update(tr.acc[k:k + 1], tr.gyr[k:k + 1], 1.0 / tr.fs)
            times.append(time.perf_counter() - t0)
    elif name == "riann":
        from riann.riann import RIANN
        r = RIANN(str(est.model_path()))
        r.set_sampling_rate(tr.fs)
        r.predict_step(tr.acc[0], tr.gyr[0])
        for k in range(repeats):
            t0 = time.perf_counter()
            r.predict_step(tr.acc[k], tr.gyr[k])
            times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run(quick: bool = False) -> dict:
    tr, src = _trial(quick)
    repeats = 1 if quick else 3
    rows, latency, notes = [], [], []
    for name in ("modela", "modelb", "modelc", "gru", "riann"):
        try:
            est = imubench.get_estimator(name)
            est.estimate(tr)  # load weights, warm up
        except Exception as exc:  # noqa: BLE001 - e.g. no shipped weights: say so, measure the rest
            notes.append(f"{name}: not measured ({type(exc).__name__}: {exc})")
            continue
        cands = {"imubench": lambda e=est: e.estimate(tr)}
        if name == "riann":
            from riann.riann import RIANN
            ref = RIANN(str(est.model_path()))
            ref.set_sampling_rate(tr.fs)
            cands["riann predict_sequence"] = lambda r=ref: r.predict_sequence(tr.acc, tr.gyr)
        t = compare(cands, repeats=repeats, warmup=0)
        sec = t["imubench"]["median_s"]
        row = {"estimator": name, "samples/s": tr.n / sec}
        if name in ("modela", "modelb", "modelc"):
            # windows are cut from the network's input: the trial resampled to its input rate, if it has one
            rate = float(getattr(est._net(), "input_rate", 0.0))
            n_in = len(resample_signal(tr.acc, tr.fs, rate)[0]) if rate > 0 else tr.n
            row["windows/s"] = len(range(0, n_in, est.stride)) / sec
            row["stride"] = est.stride
            row["input rate (Hz)"] = rate or tr.fs
        if "riann predict_sequence" in t:
            row["riann's own samples/s"] = tr.n / t["riann predict_sequence"]["median_s"]
            row["× riann"] = t["riann predict_sequence"]["median_s"] / sec
        rows.append(row)
        compute = _one_output_s(est, tr, name, 2 if quick else 50)
        look = est.tags.lookahead_for(tr.fs)  # windows declared in seconds (resampled input) count too
        latency.append({"estimator": name, "compute per output (ms)": 1e3 * compute, "look-ahead (samples)": look,
                        "look-ahead (ms)": 1e3 * look / tr.fs,
                        "total latency (ms)": 1e3 * (compute + look / tr.fs)})
    notes.append("throughput: the whole trial in batched windows (Models A/B/C, torch, 1 thread unless set) or one "
                 "sequence call (GRU, RIANN); latency: one new output in a streaming deployment — one window "
                 "forward (A/B/C) or one recurrent step (GRU, RIANN's predict_step) — plus the look-ahead at the "
                 "trial's rate")
    return {"title": TITLE, "description": f"On {src}.",
            "tables": {"Batched inference": rows, "Real-time latency per sample": latency}, "notes": notes}
