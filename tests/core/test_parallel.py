"""Grid threads (issue 17): setting chunks start on whole vector lanes, cover every setting once,
and any number of threads gives the same bits, for the grid kernels and the grid metric pass;
the vectorisable atan2 of the metric pass stays within 2 ulp of libm's."""
import math

import numpy as np
import pytest

from imubench.core import parallel
from imubench.core.fastmetrics import FAST_METRICS, atan2_pos, evaluate_fast, grid_metrics
from imubench.core.jit import njit
from imubench.estimators import get_estimator


@pytest.mark.parametrize("n", [1, 3, 4, 5, 7, 8, 30, 31, 33])
@pytest.mark.parametrize("chunks", [1, 2, 3, 8])
def test_lane_chunks_cover_every_setting_once_on_lane_starts(n, chunks):
    parts = parallel.lane_chunks(n, chunks, 4)
    assert parts[0][0] == 0 and parts[-1][1] == n
    assert all(a[1] == b[0] for a, b in zip(parts[:-1], parts[1:], strict=True))
    assert all(lo % 4 == 0 and hi > lo for lo, hi in parts)
    assert len(parts) == min(chunks, -(-n // 4))


def test_run_chunks_calls_every_chunk_on_threads():
    seen = []
    parallel.run_chunks(lambda lo, hi: seen.append((lo, hi)), 30, 4, threads=2)
    assert sorted(seen) == [(0, 16), (16, 30)]
    parallel.run_chunks(lambda lo, hi: seen.append((lo, hi)), 0, 4, threads=2)   # nothing to do
    assert len(seen) == 2
    with pytest.raises(ZeroDivisionError):
        parallel.run_chunks(lambda lo, hi: 1 / 0, 30, 4, threads=2)


def test_a_forked_child_gets_its_own_pool():
    """A runner worker forked after a grid ran in its parent must not wait on the parent's threads."""
    import multiprocessing

    parallel.run_chunks(lambda lo, hi: None, 30, 4, threads=2)
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        assert pool.apply_async(_chunks_in_child).get(timeout=60) == [(0, 16), (16, 30)]


def _chunks_in_child():
    seen = []
    parallel.run_chunks(lambda lo, hi: seen.append((lo, hi)), 30, 4, threads=2)
    return sorted(seen)


def test_grid_threads_from_the_environment(monkeypatch):
    monkeypatch.setenv(parallel.THREADS_ENV, "3")
    assert parallel.grid_threads() == 3
    monkeypatch.delenv(parallel.THREADS_ENV)
    assert parallel.grid_threads() >= 1
    for bad in ("0", "two"):
        monkeypatch.setenv(parallel.THREADS_ENV, bad)
        with pytest.raises(ValueError, match=parallel.THREADS_ENV):
            parallel.grid_threads()


@njit(error_model="numpy")
def _atan2_all(y, x, out):  # pragma: no cover - compiled
    for i in range(y.shape[0]):
        out[i] = atan2_pos(y[i], x[i])


def test_atan2_pos_is_within_2_ulp_of_libm():
    rng = np.random.default_rng(3)
    y = np.abs(rng.standard_normal(100_000)) * 10.0 ** rng.uniform(-12, 6, 100_000)
    x = np.abs(rng.standard_normal(100_000)) * 10.0 ** rng.uniform(-12, 6, 100_000)
    edge = [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0), (math.tan(math.pi / 8), 1.0), (1e-300, 1.0),
            (1.0, 1e-300), (3.0, 4.0), (2.0 ** 0.5, 1.0)]
    y = np.concatenate([y, [e[0] for e in edge]])
    x = np.concatenate([x, [e[1] for e in edge]])
    out = np.empty_like(y)
    _atan2_all(y, x, out)
    ref = np.arctan2(y, x)
    assert np.all(np.abs(out - ref) <= 2 * np.spacing(np.maximum(ref, 1e-300)))
    assert out[-len(edge)] == 0.0 and out[-len(edge) + 2] == math.pi / 2


@pytest.fixture(scope="module")
def grid(synthetic_trials):
    tr = synthetic_trials[3]
    settings = [{"beta": b} for b in np.linspace(0.0, 0.5, 31)]
    return tr, settings


def test_any_thread_count_gives_the_same_bits(grid, monkeypatch):
    tr, settings = grid
    est = get_estimator("madgwick9d")
    runs = {}
    for threads in ("1", "2", "3"):
        monkeypatch.setenv(parallel.THREADS_ENV, threads)
        q = est.estimate_grid([tr], settings)[0]
        runs[threads] = (np.ascontiguousarray(q).view(np.int64), grid_metrics(q, tr.quat_ref, tr.eval_mask))
    for threads in ("2", "3"):
        assert np.array_equal(runs[threads][0], runs["1"][0])
        assert np.array_equal(runs[threads][1], runs["1"][1], equal_nan=True)


def test_metric_pass_bits_do_not_depend_on_the_grid_around_a_setting(grid):
    """A setting's metrics are the same whatever its lane, chunk or grid size (the defaults ride
    along with the grid in grid_search), and equal the runner's evaluate_fast to 1e-13 deg."""
    tr, settings = grid
    q = get_estimator("madgwick9d").estimate_grid([tr], settings)[0]
    full = grid_metrics(q, tr.quat_ref, tr.eval_mask)
    for a, b in ((0, 1), (5, 6), (3, 10), (29, 31)):
        for threads in (1, 2):
            part = grid_metrics(q[a:b], tr.quat_ref, tr.eval_mask, threads=threads)
            assert np.array_equal(part, full[a:b], equal_nan=True), (a, b, threads)
    for p in (0, 7, 30):
        one = evaluate_fast(tr, q[p])
        for j, m in enumerate(FAST_METRICS):
            assert full[p, j] == pytest.approx(one[m], abs=1e-13), m


def test_kernels_compile_one_read_only_signature(synthetic_trials):
    """6D and 9D, one trial (a trial's read-only arrays) and several (concatenated copies):
    one signature per kernel, so one cache entry to load."""
    trs = synthetic_trials[:3]
    for name in ("madgwick", "madgwick9d", "mahony", "mahony9d"):
        est = get_estimator(name)
        est.estimate(trs[0])
        est.estimate_grid(trs, [{}, {}])
        est.estimate_grid(trs[:1], [{}, {}, {}])
    from imubench.estimators.classical import madgwick, mahony
    for kernel in (madgwick.madgwick_kernel, madgwick.madgwick_grid_kernel, mahony.mahony_kernel,
                   mahony.mahony_grid_kernel):
        assert len(kernel.signatures) == 1, kernel.signatures
        assert all(not a.mutable for a in kernel.signatures[0][:4])


def test_first_calls_from_two_threads_compile_into_the_kernel_cache(monkeypatch, tmp_path):
    """Two threads creating kernels at once (a grid's chunks) both see the per-code-hash cache
    directory while numba builds their dispatchers: numba reads the process-wide CACHE_DIR then,
    and an interleaved restore once left it empty, so numba cached a kernel under the working
    directory instead (abspath(""))."""
    import threading
    import time

    import numba

    from imubench.core import jit

    monkeypatch.setenv(jit.NUMBA_CACHE_ENV, str(tmp_path))
    seen: list[str] = []
    real = numba.njit

    def slow_njit(*args, **kwargs):
        time.sleep(0.2)               # hold the first thread inside while the second one starts
        seen.append(numba.config.CACHE_DIR)
        return real(*args, **kwargs)

    monkeypatch.setattr(numba, "njit", slow_njit)
    before = numba.config.CACHE_DIR
    kernels = [njit()(lambda x: x + 1.0), njit()(lambda x: x + 2.0)]
    threads = [threading.Thread(target=lambda k=k: k.dispatcher) for k in kernels]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert seen == [str(jit.kernel_cache_dir())] * 2
    assert numba.config.CACHE_DIR == before      # restored after both


# -- whole items on threads ------------------------------------------------------------------
def test_map_threads_keeps_order_reports_in_the_caller_and_runs_chunks_inline():
    import threading
    import time

    caller = threading.current_thread()
    seen, inner = [], []

    def fn(x):
        time.sleep(0.02 * (3 - x % 3))                       # finish out of order
        parallel.run_chunks(lambda lo, hi: inner.append((threading.current_thread().name, lo, hi)), 16, 4)
        return x * x, parallel.grid_threads(), threading.current_thread().name

    out = parallel.map_threads(fn, list(range(6)), 2,
                               done=lambda i, x, r: seen.append((i, x, threading.current_thread() is caller)))
    assert [r[0] for r in out] == [x * x for x in range(6)]
    assert {r[1] for r in out} == {1}                         # threads_here(1) inside every item
    assert len({r[2] for r in out}) == 2 and all(r[2].startswith("imubench-task") for r in out)
    assert sorted(i for i, _, _ in seen) == list(range(6)) and all(c for _, _, c in seen)
    assert all(lo == 0 and hi == 16 for _, lo, hi in inner)   # one chunk: all settings in the item's thread
    assert {name for name, _, _ in inner} == {r[2] for r in out}


def test_map_threads_reports_each_item_as_it_finishes():
    """``done`` runs while other items still run (a progress display moves per item)."""
    import threading

    first_reported = threading.Event()

    def fn(x):
        return True if x == 0 else first_reported.wait(10)

    out = parallel.map_threads(fn, [0, 1], 2, done=lambda i, x, r: first_reported.set() if x == 0 else None)
    assert out == [True, True]


def test_map_threads_raises_the_first_failed_item_and_cancels_the_rest():
    import threading
    import time

    gate = threading.Event()
    ran = []

    def fn(x):
        ran.append(x)
        if x == 1:
            gate.wait(5)
            raise ValueError("item 1")
        if x == 2:
            gate.set()
            raise KeyError("item 2")
        time.sleep(0.2)
        return x

    with pytest.raises(ValueError, match="item 1"):       # 2 failed first in time, 1 first in order
        parallel.map_threads(fn, [1, 2, 3, 4, 5, 6, 7, 8], 2)
    assert 8 not in ran                                    # not started: cancelled


def test_map_threads_starts_nothing_more_when_the_caller_is_interrupted():
    import time

    ran = []

    def fn(x):
        ran.append(x)
        time.sleep(0.05)
        return x

    def interrupt(i, x, r):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        parallel.map_threads(fn, list(range(20)), 2, done=interrupt)
    time.sleep(0.3)
    assert len(ran) <= 4


def test_threads_here_is_per_thread_and_restored(monkeypatch):
    import threading

    monkeypatch.setenv(parallel.THREADS_ENV, "3")
    seen = []
    with parallel.threads_here(1):
        assert parallel.grid_threads() == 1
        t = threading.Thread(target=lambda: seen.append(parallel.grid_threads()))
        t.start()
        t.join()
        with parallel.threads_here(None):
            assert parallel.grid_threads() == 1
    assert seen == [3] and parallel.grid_threads() == 3
