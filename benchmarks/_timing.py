"""Timing helpers the IK benchmarks share: per-call latency and batch throughput.

On a machine shared with other jobs the wall clock also counts time spent waiting for a core;
the thread's CPU clock does not, so both are measured. Cases compared by a ratio are timed in
alternating runs, so that a burst of load hits every case alike.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

import numpy as np


def median_us(fn: Callable, items: Iterable) -> tuple[float, float]:
    """Median and 95th percentile wall-clock time of fn(x) over the items [µs]."""
    times = []
    for x in items:
        t0 = time.perf_counter()
        fn(x)
        times.append(time.perf_counter() - t0)
    t = np.array(times) * 1e6
    return float(np.median(t)), float(np.percentile(t, 95))


def cpu_median_us(fn: Callable, items: Iterable) -> float:
    """Median CPU time of this thread per call of fn(x) over the items [µs]: the latency on a
    core of its own."""
    times = []
    for x in items:
        t0 = time.thread_time_ns()
        fn(x)
        times.append(time.thread_time_ns() - t0)
    return float(np.median(times)) / 1e3


def tiled(goals: np.ndarray, total: int) -> np.ndarray:
    """``total`` goals (total, N): the given ones repeated."""
    return np.tile(goals, (total // len(goals) + 1, 1))[:total]


def batch_rates(solvers: dict, batch: np.ndarray, runs: int = 3) -> dict:
    """Throughput of ``solve_batch`` for each named solver on one batch, runs alternated.

    Args:
        solvers: name → an object with ``solve_batch(goals)`` (an ``IKBundle``).
        batch: Goals, shape (B, N).
        runs: Runs per solver; the median counts.

    Returns:
        name → (goals per wall-clock second, goals per thread-CPU second).
    """
    for s in solvers.values():
        s.solve_batch(batch[:100])  # warm caches
    walls: dict = {k: [] for k in solvers}
    cpus: dict = {k: [] for k in solvers}
    for _ in range(runs):
        for k, s in solvers.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            s.solve_batch(batch)
            walls[k].append(time.perf_counter() - t0)
            cpus[k].append(time.thread_time() - c0)
    n = len(batch)
    return {k: (n / float(np.median(walls[k])), n / float(np.median(cpus[k]))) for k in solvers}
