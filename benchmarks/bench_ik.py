"""IK runtime benchmark: latency, throughput and exactness of the bundle, side by side.

Cases: the default first-order bundle (``models/default.model.npz`` from ``make all``, a
first-order tree with 46 regions, exported here), the bundle validate selected on the default
table (``models/ik_bundle.npz``; for a higher-order selection only latency, throughput and
size are measured, since the OSQP and BVLS references solve first-order problems), and the
model selected on the shared finger data (``models/finger_bundle.npz`` from ``make finger``; when that is
missing, a first-order tree with 40 regions fitted here on the shared data). For each case,
in one run:

* single-goal latency of ``IKBundle.solve`` (median, p95) — target ≤ 30 µs;
* a Python loop of OSQP over the same regions (each region's solver set up once, only the
  goal updated, eps 1e-10, polishing), timed in blocks alternating with the bundle's —
  target: the bundle ≥ 50× faster;
* ``scipy.optimize.minimize`` (L-BFGS-B, analytic gradient) on one global fifth-order model
  of the same table — target: the bundle faster;
* objective against an exact reference (scipy BVLS in every region) — target ≤ 1e-9 relative;
* batched throughput of ``solve_batch`` (median of three runs) — target ≥ 200,000 goals/s;
* load time and bundle size;
* for a third-order tree model: how often the selector tree's region is the best region;
* the compiled C solver beside numpy on the finger data's 46-region tree
  (``benchmarks/_c_solver.py``): ctypes call, ``backend="c"``, a C loop with its operation
  count, batch throughput — target: the ctypes call ≥ 10× faster than numpy's single goal.

Issue #18's sections, whose ratios end the run in one ``[targets]`` list, each flagged met or
missed (thread-CPU time; the cases of a ratio timed in alternating blocks of the same run):

* ``[before/after]``: the same bundles and goals (finger data: P = 2 first order, orders 2
  and 5; simulated P = 3, 4) under main before #18, main before the speed work and this tree,
  one process per run — target: P = 2 single and batch no worse than before #18;
* ``[higher order]``: orders 2-5 with the tree selector against the first-order bundle of the
  same table — target ≤ 10×; objective within 1e-6 relative of ``least_squares`` (trf, box)
  from the region centre, or better; batch throughput beside a loop of single solves;
* ``[motors]``: first-order trees of P = 2, 3, 4 with the same number of regions (P = 3:
  ``make three``'s bundle when it exists) — target: P = 3 ≤ 3× and P = 4 ≤ 6× P = 2, single and
  batch; objective against BVLS in every region.

Goals are the model's own predictions at random motor positions plus 1 mm noise per
coordinate. Usage: ``python benchmarks/bench_ik.py [--quick] [--targets]`` (``--targets``:
only issue #18's sections).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _timing import batch_rates, cpu_median_us, median_us, tiled  # noqa: E402

from pipeline.runtime import IKBundle  # noqa: E402

FINGER = ROOT / "data" / "external" / "learning-cube-finger"
QUICK = "--quick" in sys.argv
TARGETS_ONLY = "--targets" in sys.argv
"""Only the sections with issue #18's targets: before/after, higher order, motors."""


def _goals(ik: IKBundle, count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(ik.lower, ik.upper, (count, ik.n_motors))
    return ik.predict(alpha) + rng.normal(scale=1e-3, size=(count, ik.model.s0.shape[0]))


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level prints (OSQP reports 'Polishing not needed' on stdout even when not verbose)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def _first_order_arrays(ik: IKBundle) -> tuple[np.ndarray, ...]:
    """J (R, N, P), c (R, N), lo, hi (R, P) of a first-order box bundle, from its public model."""
    J, c = ik.model.first_order_terms()
    boxes = ik.model.partition.boxes
    return J, c, boxes[..., 0], boxes[..., 1]


def _osqp_loop(ik: IKBundle, goals: np.ndarray) -> tuple[float, np.ndarray]:
    """Per goal: every region's QP by OSQP (set up once per region, q updated), best kept."""
    from tests.reference_ik import OSQPRegions

    loop = OSQPRegions(*_first_order_arrays(ik))
    t0 = time.perf_counter()
    objs = [loop.best_objective(g) for g in goals]
    return (time.perf_counter() - t0) / len(goals) * 1e6, np.array(objs)


def _interleaved_with_osqp(
    ik: IKBundle, goals: np.ndarray, n_osqp: int, blocks: int = 5
) -> tuple[float, np.ndarray, float]:
    """OSQP loop and bundle timed in alternating blocks, so a burst of load hits both.

    Returns:
        OSQP per goal [µs] and the bundle's median latency [µs], each the median over the
        blocks, and OSQP's objectives for the first ``n_osqp`` goals.
    """
    k, per = max(1, n_osqp // blocks), len(goals) // blocks
    osqp_us, ours_us, objs = [], [], []
    for b in range(blocks):
        with _quiet_stdout():
            us, obj = _osqp_loop(ik, goals[b * k : (b + 1) * k])
        osqp_us.append(us)
        objs.append(obj)
        ours_us.append(median_us(ik.solve, goals[b * per : (b + 1) * per])[0])
    return float(np.median(osqp_us)), np.concatenate(objs), float(np.median(ours_us))


def _global_fifth_order(table_alpha: np.ndarray, table_shapes: np.ndarray, ik: IKBundle):
    from pipeline.models.fit import FitConfig, FitData, fit_model

    data = FitData(
        table_alpha,
        table_shapes,
        table_shapes[0],
        ik.lower.copy(),
        ik.upper.copy(),
        ik.marker_ids.copy(),
    )
    return fit_model(data, FitConfig(order=5, partition="grid", regions=1, selector=False))


def _scipy_minimize(model, goals: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    from scipy.optimize import minimize

    start = 0.5 * (lower + upper)
    bounds = list(zip(lower, upper, strict=True))

    def fun(a, g):
        e = model.predict(a, region=0) - g
        return 0.5 * float(e @ e), model.jacobian(a, region=0).T @ e

    t0 = time.perf_counter()
    for g in goals:
        minimize(fun, start, args=(g,), jac=True, method="L-BFGS-B", bounds=bounds)
    return (time.perf_counter() - t0) / len(goals) * 1e6


def _reference_objectives(ik: IKBundle, goals: np.ndarray) -> np.ndarray:
    from tests.reference_ik import bvls_regions

    arrays = _first_order_arrays(ik)
    return np.array([bvls_regions(*arrays, g)[1] for g in goals])


def _row(name: str, value: str, target: str) -> None:
    print(f"  {name:<44} {value:>26}   target {target}")


def bench_case(label: str, path: Path, table: tuple[np.ndarray, np.ndarray] | None) -> None:
    print(f"\n[{label}] {path}")
    loads = []
    for _ in range(5 if QUICK else 15):
        t0 = time.perf_counter()
        ik = IKBundle.load(path)
        loads.append(time.perf_counter() - t0)
    m = ik.manifest
    print(
        f"  model: {m['partition']}, {m['regions']} regions, order {m['order']}, P = {ik.n_motors}, N = {ik.model.s0.shape[0]}"
    )
    n_single = 500 if QUICK else 3000
    goals = _goals(ik, n_single)
    for g in goals[:200]:
        ik.solve(g)  # warm caches
    med, p95 = median_us(ik.solve, goals)
    cpu = cpu_median_us(ik.solve, goals)
    _row(
        "single-goal latency, IKBundle.solve (wall)",
        f"{med:.1f} µs (p95 {p95:.1f})",
        "≤ 30 µs median",
    )
    _row("  same, thread CPU time", f"{cpu:.1f} µs", "≤ 30 µs median")
    n_osqp = 10 if QUICK else 40
    if m["order"] > 1:
        # OSQP and BVLS solve the first-order problem: they are references for order-1 bundles.
        print(
            f"  (order {m['order']}: projected LM per region; first-order reference rows skipped)"
        )
        _batch_and_size(ik, goals, loads, path)
        return
    osqp_us, osqp_obj, ours_us = _interleaved_with_osqp(ik, goals, n_osqp)
    _row("OSQP loop over the regions, per goal", f"{osqp_us:.0f} µs", "")
    _row(
        "  speed-up of the bundle over OSQP",
        f"{osqp_us / ours_us:.0f}× ({ours_us:.1f} µs beside it)",
        "≥ 50×",
    )
    if table is not None:
        fifth = _global_fifth_order(*table, ik)
        n_min = 20 if QUICK else 100
        min_us = _scipy_minimize(fifth, goals[:n_min], ik.lower, ik.upper)
        _row("scipy minimize, global 5th-order, per goal", f"{min_us:.0f} µs", "")
        _row("  speed-up of the bundle over minimize", f"{min_us / med:.0f}×", "> 1×")
    n_ref = 50 if QUICK else 300
    ref = _reference_objectives(ik, goals[:n_ref])
    ours = np.array([ik.solve(g).objective for g in goals[:n_ref]])
    rel = np.abs(ours - ref) / np.maximum(ref, 1e-300)
    _row(
        "objective vs BVLS reference, max rel. diff",
        f"{rel.max():.1e} (abs {np.abs(ours - ref).max():.1e} m²)",
        "≤ 1e-9",
    )
    osqp_rel = np.abs(ours[:n_osqp] - osqp_obj) / np.maximum(ref[:n_osqp], 1e-300)
    _row("objective vs OSQP loop, max rel. diff", f"{osqp_rel.max():.1e}", "(OSQP's own accuracy)")
    _batch_and_size(ik, goals, loads, path)


def _batch_and_size(ik: IKBundle, goals: np.ndarray, loads: list[float], path: Path) -> None:
    per_goal_s = 1e-6 if ik.manifest["order"] == 1 else 1e-3
    total = int(min(300_000, 20.0 / per_goal_s)) if not QUICK else 50_000
    runs = 1 if per_goal_s > 1e-6 else 3  # median of three for the fast bundles
    rate, cpu_rate = batch_rates({"bundle": ik}, tiled(goals, total), runs)["bundle"]
    _row(
        f"batched throughput, solve_batch of {total:,} (wall)",
        f"{rate:,.0f} goals/s",
        "≥ 200,000 goals/s",
    )
    _row("  same, per thread CPU second", f"{cpu_rate:,.0f} goals/s", "≥ 200,000 goals/s")
    _row("load time, IKBundle.load (median)", f"{np.median(loads) * 1e3:.1f} ms", "")
    _row("bundle size", f"{path.stat().st_size / 1024:.1f} KiB", "")


def bench_tree_pick(table: tuple[np.ndarray, np.ndarray]) -> None:
    """How often the selector's region is the best one, for a third-order tree model."""
    from pipeline.export import export_bundle
    from pipeline.models.fit import FitConfig, FitData, fit_model

    alpha, shapes = table
    data = FitData(
        alpha,
        shapes,
        shapes[0],
        alpha.min(axis=0),
        alpha.max(axis=0),
        np.arange(shapes.shape[1] // 3),
    )
    model = fit_model(data, FitConfig(order=3, partition="tree", regions=9))
    with tempfile.TemporaryDirectory() as tmp:
        model.save(Path(tmp) / "m.model.npz")
        export_bundle(Path(tmp) / "m.model.npz", Path(tmp) / "m.npz")
        tree = IKBundle.load(Path(tmp) / "m.npz", policy="tree")
        first = IKBundle.load(Path(tmp) / "m.npz", policy="first_order")
        best = IKBundle.load(Path(tmp) / "m.npz", policy="best")
        best._solver.best_k = model.n_regions  # every region: the reference
    rng = np.random.default_rng(1)
    goals = model.predict(rng.uniform(data.lower, data.upper, (60 if QUICK else 300, 2)))
    print(
        f"\n[higher order] finger data, tree partition, 9 regions, order 3, {len(goals)} reachable goals"
    )
    for name, ik in (("tree", tree), ("first_order", first), ("best (all regions)", best)):
        med, _ = median_us(ik.solve, goals)
        mm = np.median([ik.solve(g).residual_mm.max() for g in goals[:100]])
        _row(f"policy {name}: latency / median worst residual", f"{med:.0f} µs / {mm:.2e} mm", "")
    hits = 0
    for g in goals:
        rb, rt = best.solve(g), tree.solve(g)
        hits += rt.objective <= rb.objective + 1e-15
    _row("tree's pick is the best region", f"{hits / len(goals):.0%} of goals", "(reported)")


def _bundle(model, folder: Path, name: str) -> IKBundle:
    from pipeline.export import export_bundle

    model.save(folder / f"{name}.model.npz")
    export_bundle(folder / f"{name}.model.npz", folder / f"{name}.npz")
    return IKBundle.load(folder / f"{name}.npz")


def _cpu_us_blocks(cases: dict, blocks: int = 5) -> dict:
    """Median thread-CPU time per single solve [µs] of each (bundle, goals) case, measured in
    alternating blocks so that a burst of load hits every case alike."""
    out: dict = {k: [] for k in cases}
    for b in range(blocks):
        for k, (ik, goals) in cases.items():
            out[k].append(cpu_median_us(ik.solve, goals[b::blocks]))
    return {k: float(np.median(v)) for k, v in out.items()}


def _motor_case(p: int, folder: Path, regions: int, n_goals: int) -> tuple[IKBundle, np.ndarray]:
    """A first-order tree bundle of the simulated P-tendon finger, and goals for it."""
    from pipeline.models.fit import FitConfig, FitData, fit_model
    from tests.problems import finger_shape

    rng = np.random.default_rng(p)
    alpha = rng.uniform(0.0, 1000.0, (3000, p))
    shapes = finger_shape(alpha, p)
    data = FitData(alpha, shapes, shapes[0], np.zeros(p), np.full(p, 1000.0), np.arange(3))
    model = fit_model(data, FitConfig(order=1, partition="tree", regions=regions))
    ik = _bundle(model, folder, f"p{p}")
    goals = ik.predict(rng.uniform(0.0, 1000.0, (n_goals, p)))
    return ik, goals + rng.normal(scale=1e-3, size=goals.shape)


THREE = Path(os.environ.get("SOFTIK_BENCH_THREE", ROOT / "models" / "three_bundle.npz"))
"""`make three`'s bundle of the three-tendon finger (params-three.toml: first order, tree);
``$SOFTIK_BENCH_THREE`` names another."""


def bench_motors(folder: Path) -> None:
    """First-order bundles of P = 2, 3, 4 motors with the same number of regions."""
    n_goals = 600 if QUICK else 3000
    three = IKBundle.load(THREE) if THREE.is_file() else None
    if three is not None and (three.model.order != 1 or three.n_motors != 3):
        print(f"\n({THREE} is not a first-order P = 3 bundle: the simulated P = 3 is used)")
        three = None
    regions = three.model.n_regions if three is not None else 40
    source = (
        f"P = 3: {THREE.name} (make three, N = {three.model.s0.shape[0]})"
        if three
        else "P = 3 simulated too"
    )
    print(
        f"\n[motors] first-order trees of {regions} regions; P = 2 and 4: the simulated "
        f"P-tendon finger (tests/problems.py, 3000 samples); {source}; {n_goals} goals "
        "(prediction + 1 mm noise)"
    )
    cases = {
        p: (three, _goals(three, n_goals, seed=3))
        if p == 3 and three is not None
        else _motor_case(p, folder, regions, n_goals)
        for p in (2, 3, 4)
    }
    for ik, goals in cases.values():
        for g in goals[:100]:
            ik.solve(g)
    single = _cpu_us_blocks(cases)
    total = 20_000 if QUICK else 100_000
    rates = _alternated_rates(cases, total)
    for p, (ik, _) in cases.items():
        kernel = ik._solver._full.kernel
        label = f"P = {p} ({kernel}, {ik.model.n_regions} regions)"
        _row(f"{label}: single solve, thread CPU", f"{single[p]:.1f} µs", "")
        _row("  solve_batch, per thread CPU second", f"{rates[p]:,.0f} goals/s", "")
        if p > 2:
            limit = {3: 3.0, 4: 6.0}[p]
            _target(f"P = {p} single solve / P = 2", single[p] / single[2], limit)
            _target(f"P = {p} solve_batch time per goal / P = 2", rates[2] / rates[p], limit)
    n_ref = 30 if QUICK else 150
    for p, (ik, goals) in cases.items():
        ref = _reference_objectives(ik, goals[:n_ref])
        ours = np.array([ik.solve(g).objective for g in goals[:n_ref]])
        worst = float(np.max(np.abs(ours - ref) / ref))
        _row(f"P = {p}: objective vs BVLS in every region, max rel.", f"{worst:.1e}", "≤ 1e-9")
        _target(f"P = {p} objective vs BVLS, max relative difference", worst, 1e-9, "{:.1e}")


def _alternated_rates(cases: dict, total: int) -> dict:
    """solve_batch goals per thread-CPU second of each (bundle, goals) case, runs alternated."""
    out: dict = {k: [] for k in cases}
    for _ in range(3):
        for k, (ik, goals) in cases.items():
            out[k].append(batch_rates({k: ik}, tiled(goals, total), runs=1)[k][1])
    return {k: float(np.median(v)) for k, v in out.items()}


def bench_higher_order(table: tuple[np.ndarray, np.ndarray]) -> None:
    """Orders 2..5 with the tree selector against the first-order bundle of the same table."""
    from scipy.optimize import least_squares

    from pipeline.models.fit import FitConfig, FitData, fit_model

    alpha, shapes = table
    data = FitData(alpha, shapes, shapes[0], alpha.min(axis=0), alpha.max(axis=0), np.arange(3))
    n_goals = 200 if QUICK else 1000
    rng = np.random.default_rng(7)
    cases, models = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for order in (1, 2, 3, 4, 5):
            cfg = FitConfig(order=order, partition="tree", regions=40 if order == 1 else 9)
            models[order] = fit_model(data, cfg)
            cases[order] = _bundle(models[order], Path(tmp), f"o{order}")
    goals = cases[1].predict(rng.uniform(data.lower, data.upper, (n_goals, 2)))
    goals += rng.normal(scale=1e-3, size=goals.shape)
    for ik in cases.values():
        for g in goals[:50]:
            ik.solve(g)
    print(
        f"\n[higher order] finger data: first-order tree (40 regions) against trees of 9 regions "
        f"with the selector, orders 2-5; {n_goals} goals"
    )
    single = _cpu_us_blocks({k: (ik, goals) for k, ik in cases.items()})
    n_ls = 30 if QUICK else 150
    for order, ik in cases.items():
        if order == 1:
            _row("order 1 (numpy, exact): single solve, thread CPU", f"{single[1]:.1f} µs", "")
            continue
        _row(
            f"order {order}, tree selector: single solve, thread CPU",
            f"{single[order]:.1f} µs = {single[order] / single[1]:.1f}× order 1",
            "≤ 10×",
        )
        _target(f"order {order} single solve (tree) / order 1", single[order] / single[1], 10.0)
        model, boxes, worse = models[order], models[order].partition.boxes, []
        for g in goals[:n_ls]:
            res = ik.solve(g)
            lo, hi = boxes[res.region, :, 0], boxes[res.region, :, 1]
            ref = least_squares(
                lambda a, r=res.region, g=g, m=model: m.predict(a, region=r) - g,
                0.5 * (lo + hi),
                jac=lambda a, r=res.region, m=model: m.jacobian(a, region=r),
                bounds=(lo, hi),
                method="trf",
                xtol=1e-15,
                ftol=1e-15,
                gtol=1e-15,
            )
            worse.append((res.objective - ref.cost) / ref.cost)
        share = float(np.mean(np.array(worse) <= 1e-6))
        _row(
            "  vs least_squares (trf) from the region centre",
            f"{share:.1%} within 1e-6 or better (worst {max(worse):+.1e})",
            "within 1e-6 or better",
        )
        _target(
            f"order {order}: share within 1e-6 of least_squares or better", share, 1.0, "{:.1%}",
            higher_is_better=True,
        )  # fmt: skip
        cpu = _alternated_rates({order: (ik, goals)}, 2000 if QUICK else 10_000)[order]
        loop = 1e6 / single[order]
        _row(
            "  solve_batch, per thread CPU second",
            f"{cpu:,.0f} goals/s = {cpu / loop:.1f}× a loop of single solves",
            "vectorised",
        )


TARGETS: list[tuple[str, str, str, bool]] = []
"""Every figure with a target, in the order measured: (name, value, target, met)."""


def _target(
    name: str, value: float, limit: float, fmt: str = "{:.2f}×", higher_is_better: bool = False
) -> None:
    met = value >= limit if higher_is_better else value <= limit
    TARGETS.append(
        (name, fmt.format(value), ("≥ " if higher_is_better else "≤ ") + fmt.format(limit), met)
    )


def print_targets() -> None:
    """The figures with a target, side by side, each flagged met or missed."""
    print("\n[targets] every ratio of this run with its target")
    for name, value, target, met in TARGETS:
        print(f"  {'met   ' if met else 'MISSED'}  {name:<58} {value:>10}   target {target}")


BEFORE = {"main before #18": "968c7d7", "main before this change": "0ffe526"}
"""The 'before' commits of bench_before_after: just before the runtime restructure (issue #18),
and the last runtime change on main before the speed work on P ≥ 3 and higher orders."""

_MEASURE = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from pipeline.runtime import IKBundle
ik = IKBundle.load(sys.argv[2])
goals = np.load(sys.argv[3])
for g in goals[:100]:
    ik.solve(g)
times = []
for g in goals:
    t0 = time.thread_time_ns(); ik.solve(g); times.append(time.thread_time_ns() - t0)
batch = np.tile(goals, (int(sys.argv[4]) // len(goals) + 1, 1))[: int(sys.argv[4])]
ik.solve_batch(batch[:100])
runs = []
for _ in range(3):
    c0 = time.thread_time(); ik.solve_batch(batch); runs.append(time.thread_time() - c0)
print(json.dumps({"single_us": float(np.median(times)) / 1e3, "rate": len(batch) / float(np.median(runs))}))
"""


def _checkout(commit: str, folder: Path) -> Path | None:
    """``pipeline/`` at a commit, extracted into folder (None when the commit is not here)."""
    import subprocess

    try:
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", commit, "pipeline"], capture_output=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    folder.mkdir()
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def bench_before_after(finger: tuple[np.ndarray, np.ndarray]) -> None:
    """Single latency and batch throughput of the same bundles and goals under the commits of
    :data:`BEFORE` and this tree, each case's runs alternated, one process per run."""
    import json
    import subprocess

    from pipeline.models.fit import FitConfig, FitData, fit_model

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        roots = {k: _checkout(c, folder / c) for k, c in BEFORE.items()}
        missing = [BEFORE[k] for k, v in roots.items() if v is None]
        roots = {k: v for k, v in roots.items() if v is not None}
        roots["this tree"] = ROOT
        alpha, shapes = finger
        data = FitData(alpha, shapes, shapes[0], alpha.min(axis=0), alpha.max(axis=0), np.arange(3))
        rng = np.random.default_rng(3)
        cases = {}  # label → (bundle, goals file, batch size, repeats)
        for label, order, regions in (("P = 2", 1, 40), ("order 2", 2, 9), ("order 5", 5, 9)):
            cfg = FitConfig(order=order, partition="tree", regions=regions)
            ik = _bundle(fit_model(data, cfg), folder, f"f{order}")
            count = (1000 if QUICK else 3000) if order == 1 else 200
            goals = ik.predict(rng.uniform(data.lower, data.upper, (count, 2)))
            np.save(folder / f"f{order}.npy", goals + rng.normal(scale=1e-3, size=goals.shape))
            total = (30_000 if QUICK else 300_000) if order == 1 else 1000
            name = f"{label}, finger data, {regions} regions"
            cases[name] = (folder / f"f{order}.npz", folder / f"f{order}.npy", total, 2)
        for p in (3, 4):
            _, goals_p = _motor_case(p, folder, 40, 500)
            np.save(folder / f"goals{p}.npy", goals_p)
            name = f"P = {p}, simulated finger, 40 regions"
            cases[name] = (folder / f"p{p}.npz", folder / f"goals{p}.npy", 5000, 1)
        runs: dict = {(c, k): [] for c in cases for k in roots}
        for case, (bundle, goals_file, total, repeats) in cases.items():
            for _ in range(repeats if QUICK else repeats + 1):
                for k, root in roots.items():
                    args = [str(root), str(bundle), str(goals_file), str(total)]
                    out = subprocess.run(
                        [sys.executable, "-c", _MEASURE, *args],
                        capture_output=True,
                        text=True,
                        check=True,
                    )
                    runs[case, k].append(json.loads(out.stdout))
    names = " / ".join(f"{k} ({BEFORE.get(k, 'working tree')})" for k in roots)
    print(f"\n[before/after] the same bundles and goals under {names}; thread CPU time")
    if missing:
        print(f"  (commits {', '.join(missing)} not in this checkout's history: left out)")
    for case in cases:
        med = {
            k: {f: float(np.median([r[f] for r in runs[case, k]])) for f in ("single_us", "rate")}
            for k in roots
        }
        single = " / ".join(f"{med[k]['single_us']:.1f}" for k in roots)
        rate = " / ".join(f"{med[k]['rate']:,.0f}" for k in roots)
        _row(f"{case}: single [µs]", single, "")
        _row("  solve_batch [goals per CPU second]", rate, "")
        first = next(iter(roots))
        if case.startswith("P = 2") and first == "main before #18":
            b, a = med[first], med["this tree"]
            _target(
                "P = 2 single solve, this tree / main before #18",
                a["single_us"] / b["single_us"],
                1.0,
            )
            _target(
                "P = 2 solve_batch time per goal, this tree / main before #18",
                b["rate"] / a["rate"],
                1.0,
            )


def _numpy_call_us() -> float:
    """Median time of one tiny numpy call (adding two 3-vectors) [µs]: this machine's pace."""
    a = np.ones(3)
    runs = []
    for _ in range(7):
        t0 = time.perf_counter()
        for _ in range(20_000):
            np.add(a, a)
        runs.append((time.perf_counter() - t0) / 20_000 * 1e6)
    return float(np.median(runs))


def _default_table(bundle: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """The shape table a default bundle was fitted on, for the global fifth-order comparison."""
    name = IKBundle.load(bundle).manifest["provenance"].get("table_name")
    if not name or not (ROOT / "data" / "shapes" / name).is_file():
        return None
    from pipeline.table import read_table

    t = read_table(ROOT / "data" / "shapes" / name)
    return np.asarray(t.alpha), np.asarray(t.shapes)


def main() -> None:
    load = os.getloadavg()[0]
    print(
        f"bench_ik: load average {load:.2f} on {os.cpu_count()} cores (timings are noisy on a busy machine)"
    )
    print(
        f"  one tiny numpy call takes {_numpy_call_us():.2f} µs here (about 0.3 µs on an idle modern core)"
    )
    finger = None
    if (FINGER / "alpha.csv").is_file():
        finger = (
            np.loadtxt(FINGER / "alpha.csv", delimiter=","),
            np.loadtxt(FINGER / "shapes.csv", delimiter=","),
        )
    if TARGETS_ONLY:
        if finger is not None:
            bench_before_after(finger)
            bench_higher_order(finger)
        with tempfile.TemporaryDirectory() as tmp:
            bench_motors(Path(tmp))
        print_targets()
        return
    selected = ROOT / "models" / "ik_bundle.npz"
    first_order = ROOT / "models" / "default.model.npz"  # `make all`: tree, 46 regions, order 1
    with tempfile.TemporaryDirectory() as tmp:
        if first_order.is_file():
            from pipeline.export import export_bundle

            bundle = Path(tmp) / "default_first_order.npz"
            export_bundle(first_order, bundle)
            bench_case("default first-order bundle", bundle, _default_table(bundle))
        else:
            print(
                f"\n[default first-order bundle] {first_order} not built yet: run `make all` (skipped)"
            )
        if selected.is_file():
            bench_case("default bundle selected by validate", selected, _default_table(selected))
        else:
            print(f"\n[default bundle] {selected} not built yet: run `make all` first (skipped)")
    finger_bundle = ROOT / "models" / "finger_bundle.npz"
    with tempfile.TemporaryDirectory() as tmp:
        if not finger_bundle.is_file() and finger is not None:
            from pipeline.export import export_bundle
            from pipeline.models.fit import FitConfig, FitData, fit_model

            alpha, shapes = finger
            data = FitData(
                alpha, shapes, shapes[0], alpha.min(axis=0), alpha.max(axis=0), np.arange(3)
            )
            model = fit_model(data, FitConfig(order=1, partition="tree", regions=40))
            model.save(Path(tmp) / "finger.model.npz")
            finger_bundle = Path(tmp) / "finger_bundle.npz"
            export_bundle(Path(tmp) / "finger.model.npz", finger_bundle)
            print(
                "\n(finger bundle not built by `make finger`; using a first-order tree with 40 regions fitted here)"
            )
        if finger_bundle.is_file():
            bench_case("finger data", finger_bundle, finger)
    if finger is not None:
        bench_tree_pick(finger)
        bench_before_after(finger)
        bench_higher_order(finger)
        from _c_solver import bench_c_solver  # benchmarks/_c_solver.py: the compiled solver

        bench_c_solver(finger, _row, QUICK)
    with tempfile.TemporaryDirectory() as tmp:
        bench_motors(Path(tmp))
    print_targets()


if __name__ == "__main__":
    main()
