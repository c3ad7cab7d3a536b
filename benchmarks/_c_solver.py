"""The compiled C solver beside the numpy runtime, for ``bench_ik``: one bundle, one run.

The bundle is the finger data's first-order tree with 46 regions (``make finger``'s
FIT_ARGS), fitted here. Rows: numpy single goals (``IKBundle.solve``); the C solver through
ctypes with preallocated arrays (``softik_ik_solve`` called directly); through
``IKBundle.solve`` with ``backend="c"`` (goal check and result object included); in a C loop
(``benchmarks/c/ik_loop.c``, no Python in between) beside the floating-point operations per
goal, counted by compiling the generated solver as C++ with a counting number type
(``benchmarks/c/ik_count.cpp``); batch throughput of ``solve_batch`` for both backends. Goals
are the model's predictions at random motor positions plus 1 mm noise (all markers, unit
weights: the common controller call).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from _timing import batch_rates, median_us, tiled

from pipeline.runtime import IKBundle
from pipeline.runtime.ccode.generate import HEADER, SOURCE, c_solver_source
from pipeline.runtime.ccode.library import CFLAGS, find_compiler

HERE = Path(__file__).resolve().parent / "c"


def _fit_finger_tree(finger: tuple[np.ndarray, np.ndarray], folder: Path) -> Path:
    from pipeline.export import export_bundle
    from pipeline.models.fit import FitConfig, FitData, fit_model

    alpha, shapes = finger
    data = FitData(alpha, shapes, shapes[0], alpha.min(axis=0), alpha.max(axis=0), np.arange(3))
    model = fit_model(data, FitConfig(order=1, partition="tree", regions=46))
    model.save(folder / "finger46.model.npz")
    export_bundle(folder / "finger46.model.npz", folder / "finger46.npz")
    return folder / "finger46.npz"


def _c_loop(src, goals: np.ndarray, folder: Path) -> tuple[float, float, list[float]]:
    """(wall ns, CPU ns) per goal of the C loop, and the counted operations per goal."""
    (folder / HEADER).write_text(src.header)
    (folder / SOURCE).write_text(src.source)
    for name in ("ik_loop.c", "ik_count.cpp"):
        shutil.copy(HERE / name, folder / name)
    np.ascontiguousarray(goals, dtype=np.float64).tofile(folder / "goals.bin")
    cc = find_compiler()
    build = [*cc, CFLAGS[0], CFLAGS[1], "ik_loop.c", SOURCE, "-lm", "-o", "ik_loop"]
    subprocess.run(build, cwd=folder, check=True)
    subprocess.run(["g++", "-O1", "ik_count.cpp", "-o", "ik_count"], cwd=folder, check=True)
    out = subprocess.run(
        ["./ik_loop", "goals.bin", "20"], cwd=folder, capture_output=True, text=True, check=True
    ).stdout.split()
    ops = subprocess.run(
        ["./ik_count", "goals.bin"], cwd=folder, capture_output=True, text=True, check=True
    ).stdout.split()
    return float(out[0]), float(out[1]), [float(v) for v in ops]


def bench_c_solver(finger: tuple[np.ndarray, np.ndarray], row, quick: bool) -> None:
    """Print the C solver rows (``row(name, value, target)`` prints one)."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = _fit_finger_tree(finger, folder)
        ik = IKBundle.load(path)
        ik_c = IKBundle.load(path, backend="c")
        src = c_solver_source(path)
        print(
            f"\n[C solver] finger data, first-order tree, {ik.model.n_regions} regions, "
            f"P = {ik.n_motors}, N = {ik.model.s0.shape[0]}"
        )
        rng = np.random.default_rng(7)
        count = 500 if quick else 3000
        alpha = rng.uniform(ik.lower, ik.upper, (count, ik.n_motors))
        goals = ik.predict(alpha) + rng.normal(scale=1e-3, size=(count, ik.model.s0.shape[0]))
        goals = np.ascontiguousarray(goals)
        lib = ik_c._c  # the loaded library: call softik_ik_solve directly
        a = np.empty(ik.n_motors)
        obj, region = ctypes.c_double(), ctypes.c_int()
        a_p, o_p, r_p = a.ctypes.data, ctypes.addressof(obj), ctypes.addressof(region)
        ptrs = [g.ctypes.data for g in goals]
        solve = lib.solve

        def direct(p: int) -> None:
            solve(p, None, a_p, o_p, r_p)

        for g in goals[:200]:  # warm up both
            ik.solve(g)
            ik_c.solve(g)
        numpy_us, ctypes_us, wrapped_us = [], [], []
        for block in np.array_split(np.arange(count), 5):  # alternate, so load bursts hit all
            numpy_us.append(median_us(ik.solve, goals[block])[0])
            ctypes_us.append(median_us(direct, [ptrs[i] for i in block])[0])
            wrapped_us.append(median_us(ik_c.solve, goals[block])[0])
        numpy_us, ctypes_us = float(np.median(numpy_us)), float(np.median(ctypes_us))
        wrapped_us = float(np.median(wrapped_us))
        row("numpy single goal, IKBundle.solve", f"{numpy_us:.1f} µs", "")
        row(
            "C single goal via ctypes (preallocated)",
            f"{ctypes_us:.2f} µs ({numpy_us / ctypes_us:.0f}× numpy)",
            "≥ 10× numpy",
        )
        row(
            'C single goal via IKBundle.solve, backend="c"',
            f"{wrapped_us:.1f} µs ({numpy_us / wrapped_us:.1f}× numpy)",
            "(result object included)",
        )
        wall_ns, cpu_ns, ops = _c_loop(src, goals, folder)
        flops = ops[0] + ops[1] + ops[2] + ops[3]
        row("C loop (ik_loop.c), per goal", f"{wall_ns:.0f} ns wall, {cpu_ns:.0f} ns CPU", "")
        row(
            "  floating-point operations per goal",
            f"{flops:.0f} ({ops[0]:.0f}+ {ops[1]:.0f}× {ops[2]:.0f}/ {ops[3]:.0f}√)",
            f"{flops / cpu_ns:.1f} per CPU ns",
        )
        row("  comparisons per goal", f"{ops[4]:.0f}", "")
        total = 50_000 if quick else 300_000
        rates = batch_rates({"numpy": ik, "C": ik_c}, tiled(goals, total))  # runs alternated
        for name, (wall, cpu) in rates.items():
            row(
                f"batch throughput, {name} solve_batch of {total:,}",
                f"{wall:,.0f} goals/s ({cpu:,.0f} per CPU s)",
                "",
            )
