"""Training throughput of the learned estimators on the CPU: windows/s (Models A, B, C) and
samples/s (GRU) of a full training step (batch drawn from a TrainingSet, forward, loss, backward,
Adam step) at the shipped widths, with 1 and 2 torch threads and with glibc's default allocator
settings or ``imubench.training.memory.tune_malloc`` (``imubench train --malloc-tuning``).

Each configuration runs in its own subprocess (thread count and allocator settings are per
process), the configurations in alternation, ``repeats`` rounds; figures are medians over all
timed steps. CPU time (user + system of the process, all threads) is reported next to wall time:
on a shared machine wall time includes waiting for a core, CPU time does not.
"""
from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import time

from .common import REPO, describe

TITLE = "Learned estimators: training throughput (CPU)"

#: the shipped widths (docs/learned.md) and training batch of each model
SHIPPED = {"modela": {"filters": 32, "lstm": 32, "dense": 32}, "modelb": {"lstm": 16, "dense": 64},
           "modelc": {"filters": 32, "lstm": 32, "dense": 64}, "gru": {"hidden": 64, "layers": 2}}
TINY = {"modela": {"filters": 4, "lstm": 4, "dense": 8}, "modelb": {"lstm": 3, "dense": 8},
        "modelc": {"filters": 4, "lstm": 4, "dense": 8}, "gru": {"hidden": 8, "layers": 1}}
GRU_SEQ, GRU_TBPTT = 2000, 400   # the shipped gru.pt recipe (seq-len, tbptt); quick: 100, 50


def _child(model: str, threads: int, malloc: bool, steps: int, quick: bool) -> dict:
    """Time ``steps`` training steps (after one warm-up step) in this process, as ``imubench train``
    makes them: random window targets (or sequence starts) of a TrainingSet, loss, backward, Adam."""
    import numpy as np
    import torch

    import imubench
    from imubench.estimators.learned.losses import get_loss
    from imubench.estimators.learned.networks import build_network
    from imubench.training.data import TrainingSet
    from imubench.training.memory import tune_malloc

    applied = tune_malloc() if malloc else False
    torch.set_num_threads(threads)
    data = TrainingSet(imubench.load_dataset("synthetic", trials="slow_rotation_100hz,fast_rotation_100hz"))
    torch.manual_seed(0)
    net = build_network(model, **(TINY if quick else SHIPPED)[model])
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    seq = model == "gru"
    loss_fn = get_loss("incl" if seq else "qme")
    if seq:
        batch, seq_len, chunk = (4, 100, 50) if quick else (32, GRU_SEQ, GRU_TBPTT)
        per_step = batch * seq_len
    else:
        batch = 50 if quick else 500
        targets = data.window_targets(2)
        per_step = batch

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        if seq:
            acc, gyr, dt, q, valid = data.sequence_batch(data.sequence_starts(rng, seq_len, batch), seq_len)
            state = None
            for i in range(0, seq_len, chunk):
                sl = slice(i, i + chunk)
                pred, state = net(acc[:, sl], gyr[:, sl], dt[:, sl], state)
                v = valid[:, sl]
                (loss_fn(pred[v], q[:, sl][v]) * (v.sum() / valid.sum())).backward()
                state = state.detach()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        else:
            acc, gyr, fs, q = data.window_batch(np.sort(rng.choice(targets, batch, replace=False)), net.window)
            loss_fn(net(acc, gyr, fs), q).backward()
        opt.step()

    wall, cpu, faults = [], [], []
    for i in range(steps + 1):
        f0, c0, t0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, time.process_time(), time.perf_counter()
        step()
        if i:  # the first step warms up
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
    return {"wall": wall, "cpu": cpu, "faults": faults, "per_step": per_step, "malloc_applied": applied}


def _run_child(model: str, threads: int, malloc: bool, steps: int, quick: bool) -> dict:
    args = [sys.executable, "-m", "benchmarks.bench_training", "--child", model, str(threads), str(int(malloc)),
            str(steps), str(int(quick))]
    res = subprocess.run(args, cwd=REPO, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def run(quick: bool = False) -> dict:
    repeats, steps = (1, 2) if quick else (3, 6)
    configs = [(m, 1, True) for m in ("modela", "modelb")] + [("modelc", t, mt) for t in (1, 2) for mt in (False, True)]
    configs += [("gru", 1, True)]
    if quick:
        configs = [("modelc", 1, True), ("gru", 1, True)]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    runs: dict[tuple, list[dict]] = {c: [] for c in configs}
    for _ in range(repeats):
        for c in configs:
            runs[c].append(_run_child(*c, steps=steps, quick=quick))
    rows = []
    base = None
    for (model, threads, malloc), rs in runs.items():
        wall = statistics.median([w for r in rs for w in r["wall"]])
        cpu = statistics.median([w for r in rs for w in r["cpu"]])
        per_step = rs[0]["per_step"]
        unit = "samples/s" if model == "gru" else "windows/s"
        tuned = "yes" if malloc and rs[0]["malloc_applied"] else "no"
        row = {"model": model, "threads": threads, "malloc tuning": tuned,
               "step wall (ms)": 1e3 * wall, "step CPU (ms)": 1e3 * cpu, unit: per_step / wall,
               "page faults / step": statistics.median([f for r in rs for f in r["faults"]])}
        if model == "modelc" and ("modelc", 1, False) in runs:
            base = base or wall      # the first Model C row is 1 thread, default allocator
            row["× 1 thread default"] = base / wall
        rows.append(row)
    width = "tiny test widths" if quick else "the shipped widths"
    notes = [f"{width}; batch {'50' if quick else '500'} windows (A/B/C), "
             f"{'4' if quick else '32'} sequences × {100 if quick else GRU_SEQ} samples with backpropagation "
             f"truncated every {50 if quick else GRU_TBPTT} (GRU); data: synthetic trials",
             "page faults: minor faults of the process per step (the allocator's cost that malloc tuning removes)",
             f"load average at the start: {load:.1f} on {os.cpu_count()} cores (wall times include waiting for a core)",
             "the shipped networks were trained with 1 thread (imubench train --threads 1); 2 threads change "
             "summation order, so a run is bit-reproducible only with the thread count it was made with"]
    return {"title": TITLE, "description": describe(__doc__),
            "tables": {"Training step": rows}, "notes": notes}


if __name__ == "__main__":  # a child: python -m benchmarks.bench_training --child MODEL THREADS MALLOC STEPS QUICK
    if len(sys.argv) == 7 and sys.argv[1] == "--child":
        m, t, n = sys.argv[2], int(sys.argv[3]), int(sys.argv[5])
        print(json.dumps(_child(m, t, bool(int(sys.argv[4])), n, bool(int(sys.argv[6])))))
    else:
        sys.exit("usage: python -m benchmarks --only training")
