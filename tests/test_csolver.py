"""The generated C solver: built by the system compiler, loaded with ctypes, checked against numpy."""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import subprocess
import threading

import numpy as np
import pytest

from pipeline.errors import CSolverError, IKError
from pipeline.export import export_bundle
from pipeline.models.fit import FitConfig, fit_model
from pipeline.runtime import IKBundle, IKStatus
from pipeline.runtime.ccode.generate import HEADER, SOURCE, c_solver_source, solver_tables
from pipeline.runtime.ccode.library import CSolver, build_library, find_compiler
from tests.csolver_problems import CONFIGS, goal_sets, make_bundles

OBJ_REL = 1e-9
OBJ_FLOOR = 1e-9
"""Objectives below this [m²] (per-marker residuals of a few hundredths of a mm) are compared
at OBJ_REL * OBJ_FLOOR absolute: the rounding of ½ Σ w e² with e the difference of shapes of
about 0.1 m."""
FLOAT_OBJ_REL = 1e-4
FLOAT_SHAPE_ULP = 1e-7
"""The float build's objectives agree within FLOAT_OBJ_REL plus the most that a residual error
δ of FLOAT_SHAPE_ULP [m] per coordinate (8 float ulps of a 0.2 m coordinate; the goal's own
rounding to float is half an ulp) can change ½‖e‖²: ‖e‖‖δ‖ + ½‖δ‖². The relative bound
governs from residuals of about 1 mm."""
FLOAT_ALPHA = 0.05
"""The float build's α is within this [steps] of the double build's, plus the sensitivity
bound of :func:`_float_sensitivity` (below 0.05 steps on all but the worst-conditioned goals)."""
UNIT_ROUNDOFF = 2.0**-24
"""Unit roundoff of IEEE single precision."""


def _float_sensitivity(tables, goals, weights, alpha, region):
    """First-order bound [steps] on how far the least-squares optimum moves under single precision.

    For each goal: the region's least squares on the motors strictly inside its box at the
    double optimum α, min ‖A x + b‖ with A the weighted counted rows of J_r on the free motors
    (m × n), x the free motors' steps from the anchor and b the residual with them at the
    anchor. Householder QR in precision u is backward stable with a relative error
    ε = m n u in each column of A and in b (Higham, Accuracy and Stability of Numerical
    Algorithms, 2nd ed., Thm 19.4), and such a perturbation moves x by at most
    ε (‖b‖ + ‖A‖‖x‖) / σ_min + ε ‖A‖ ‖r‖ / σ_min² to first order (Wedin; Golub and Van Loan,
    Matrix Computations, 4th ed., 5.3.7), r the optimal residual. Returns shape (B,); 0 where
    every motor is at a bound.
    """
    out = np.zeros(len(goals))
    for i, g in enumerate(goals):
        r = int(region[i])
        free = (alpha[i] > tables.lo[r]) & (alpha[i] < tables.hi[r])
        if not free.any():
            continue
        w = np.where(np.isnan(g), 0.0, 1.0 if weights is None else weights)
        rows = w > 0
        sw = np.sqrt(w[rows])[:, None]
        offset = (tables.d[r] + tables.ref - np.nan_to_num(g))[rows]  # (m,) [m]
        y = alpha[i] - tables.anchor[r]  # (P,) [steps]
        jr = sw * tables.J[r][rows]  # (m, P)
        a = jr[:, free]
        resid = jr @ y + sw[:, 0] * offset
        b = jr @ np.where(free, 0.0, y) + sw[:, 0] * offset
        sv = np.linalg.svd(a, compute_uv=False)
        eps = a.size * UNIT_ROUNDOFF
        x = np.linalg.norm(y[free])
        out[i] = eps * (
            (np.linalg.norm(b) + sv[0] * x) / sv[-1] + sv[0] * np.linalg.norm(resid) / sv[-1] ** 2
        )
    return out


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A private cache folder for compiled solvers (SOFTIK_CACHE_DIR) for this module."""
    folder = tmp_path_factory.mktemp("ccache")
    old = os.environ.get("SOFTIK_CACHE_DIR")
    os.environ["SOFTIK_CACHE_DIR"] = str(folder)
    yield folder
    if old is None:
        del os.environ["SOFTIK_CACHE_DIR"]
    else:
        os.environ["SOFTIK_CACHE_DIR"] = old


@pytest.fixture(scope="module")
def bundles(tmp_path_factory, finger_data):
    """The bundles of csolver_problems.CONFIGS (P = 2 finger data, P = 3 synthetic; tree, grid)."""
    return make_bundles(tmp_path_factory.mktemp("cbundles"), finger_data)


@pytest.fixture(scope="module")
def solvers(bundles, cache):
    """Per bundle: the numpy bundle, the double C solver and the float C solver."""
    out = {}
    for name, path in bundles.items():
        src = c_solver_source(path)
        out[name] = (IKBundle.load(path), CSolver.for_source(src), CSolver.for_source(src, "float"))
    return out


def _weights_rows(g, w):
    return None if w is None else np.broadcast_to(w, g.shape)


def _objective_in(ik, alpha, region, g, w):
    """½ Σ w (s − g)² [m²] of the numpy model of ``region`` at ``alpha``, NaN entries left out."""
    e = ik.model.predict(alpha, region=region) - np.where(np.isnan(g), 0.0, g)
    weight = np.where(np.isnan(g), 0.0, 1.0 if w is None else w)
    return 0.5 * np.sum(weight * e * e, axis=-1)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_c_solver_answers_as_the_numpy_runtime(solvers, name):
    """On every kind of goal the C objective is numpy's within 1e-9; same region: α within 1e-6 steps; else a tie."""
    ik, c, _ = solvers[name]
    boxes = ik.model.partition.boxes
    total = 0
    for kind, batches in goal_sets(ik).items():
        for g, w in batches:
            ref = ik.solve_batch(g, w)
            alpha, obj, region, res, codes = c.solve_batch(g, _weights_rows(g, w))
            total += len(g)
            assert np.all(codes >= 0), kind
            tol = OBJ_REL * np.maximum(ref.objective, OBJ_FLOOR)
            assert np.all(np.abs(obj - ref.objective) <= tol), kind
            same = region == ref.region
            assert np.all(np.abs(alpha - ref.alpha)[same] <= 1e-6), kind
            # a different region is a tie: C's α lies in C's region and achieves C's objective there
            other = np.flatnonzero(~same)
            assert np.all(alpha[other] >= boxes[region[other], :, 0] - 1e-9)
            assert np.all(alpha[other] <= boxes[region[other], :, 1] + 1e-9)
            for i in other:
                again = _objective_in(ik, alpha[i], int(region[i]), g[i], w)
                assert abs(again - obj[i]) <= tol[i], kind
            status = np.where(codes == 0, IKStatus.OPTIMAL.value, IKStatus.OUTSIDE_WORKSPACE.value)
            near_edge = np.abs(np.nanmax(ref.residual_mm, axis=1) - ik.tolerance_mm) < 1e-6
            assert np.all((status == ref.status) | near_edge), kind
            np.testing.assert_allclose(
                res[same], ref.residual_mm[same], rtol=0, atol=1e-6, equal_nan=True
            )
    assert total >= 2000


TINY_OBJ = 1e-18
"""Objectives [m²] below 1e-9 compare at this absolute: the rounding of ½‖e‖² formed about
a reference shape, with residuals of a few µm."""


@pytest.mark.parametrize("name", list(CONFIGS))
def test_numpy_runtime_is_exact_on_ill_conditioned_goals(bundles, name):
    """On goals of P or P + 1 coordinates (κ up to 10⁷) numpy's objective, single and batch, is BVLS-in-every-region's within 1e-9 (1e-18 m² when tiny); same region: α within 1e-6 steps."""
    from tests.reference_ik import bvls_regions

    ik = IKBundle.load(bundles[name])
    J, off = ik._solver.J, ik._solver.c
    lo, hi = ik.model.partition.boxes[..., 0], ik.model.partition.boxes[..., 1]
    count = 0
    for g, w in goal_sets(ik)["few"]:
        batch = ik.solve_batch(g, w)
        for i in range(len(g)):
            seen = ~np.isnan(g[i])
            x, obj, r, _ = bvls_regions(J, off, lo, hi, np.where(seen, g[i], 0.0), 1.0 * seen)
            tol = max(OBJ_REL * obj, TINY_OBJ)
            one = ik.solve(g[i])
            for alpha, objective, region in (
                (batch.alpha[i], batch.objective[i], batch.region[i]),
                (one.alpha, one.objective, one.region),
            ):
                assert abs(objective - obj) <= tol, (i, objective, obj)
                if region == r:
                    assert np.abs(alpha - x).max() <= 1e-6, (i, alpha, x)
            count += 1
    assert count == 240


@pytest.mark.parametrize("name", list(CONFIGS))
def test_c_solver_is_exact_on_ill_conditioned_goals(solvers, name):
    """On goals of P or P + 1 coordinates the C optimum is scipy's BVLS optimum in its region, and never worse than numpy's."""
    from scipy.optimize import lsq_linear

    ik, c, _ = solvers[name]
    J, off = ik._solver.J, ik._solver.c
    boxes = ik.model.partition.boxes
    worst = 0.0
    for g, w in goal_sets(ik)["few"]:
        ref = ik.solve_batch(g, w)
        alpha, obj, region, _, codes = c.solve_batch(g, w)
        assert np.all(codes >= 0)
        assert np.all(obj <= ref.objective + OBJ_REL * np.maximum(ref.objective, OBJ_FLOOR))
        for i in range(len(g)):
            r, rows = int(region[i]), ~np.isnan(g[i])
            box = (boxes[r, :, 0], boxes[r, :, 1])
            bvls = lsq_linear(J[r][rows], (g[i] - off[r])[rows], box, method="bvls", tol=1e-15)
            e = J[r][rows] @ bvls.x + off[r][rows] - g[i][rows]
            assert abs(obj[i] - 0.5 * e @ e) <= OBJ_REL * max(obj[i], OBJ_FLOOR)
            worst = max(worst, float(np.abs(alpha[i] - bvls.x).max()))
    assert worst <= 1e-6


def _at_bounds(alpha, lo, hi):
    """Which motors sit exactly on a bound of their region's box (the solvers write bounds exactly)."""
    return (alpha == lo) | (alpha == hi)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_float_build_agrees_with_the_double_build(solvers, name):
    """On every goal the float objective is within 1e-4 of the double's and the float α 1e-4-optimal in the double model; α is within 0.05 steps plus the sensitivity bound but where it lies on another face."""
    ik, c, cf = solvers[name]
    tables = solver_tables(ik.model)
    lo32, hi32 = (np.float32(b) for b in (tables.lo, tables.hi))
    compared, sensitive, other_faces = 0, 0, 0
    for kind, batches in goal_sets(ik).items():
        for g, w in batches:
            wr = _weights_rows(g, w)
            alpha, obj, region, _, codes = c.solve_batch(g, wr)
            af, of, rf, _, cfcodes = cf.solve_batch(g, wr)
            assert np.all(cfcodes >= 0), kind
            delta = np.sqrt(g.shape[1]) * FLOAT_SHAPE_ULP
            tol = FLOAT_OBJ_REL * obj + np.sqrt(2.0 * obj) * delta + 0.5 * delta**2
            assert np.all(np.abs(of - obj) <= tol), kind
            # the float α, clipped to the double boxes, in the double model: near-optimal
            inside = np.clip(af.astype(np.float64), tables.lo[rf], tables.hi[rf])
            again = np.array(
                [_objective_in(ik, a, int(r), x, w) for a, r, x in zip(inside, rf, g, strict=True)]
            )
            assert np.all(again - obj <= tol), kind
            same = np.flatnonzero(rf == region)
            bound = FLOAT_ALPHA + _float_sensitivity(tables, g[same], w, alpha[same], region[same])
            near = np.abs(af - alpha)[same].max(axis=1) <= bound
            # beyond the bound only where the float optimum lies on another face of the box
            fixed = _at_bounds(alpha[same], tables.lo[region[same]], tables.hi[region[same]])
            face = np.all(fixed == _at_bounds(af[same], lo32[rf[same]], hi32[rf[same]]), axis=1)
            assert np.all(near | ~face), kind
            compared += len(same)
            sensitive += int(np.sum(bound > 2 * FLOAT_ALPHA))
            other_faces += int(np.sum(~near))
    assert compared >= 2000 and sensitive <= 0.02 * compared and other_faces <= 0.01 * compared


def _one(c: CSolver, goal, weights=None, alpha_out=True):
    """One softik_ik_solve call: (code, alpha, objective, region), outputs pre-filled with sentinels."""
    g = None if goal is None else np.ascontiguousarray(goal, dtype=np.float64)
    w = None if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    alpha = np.full(c.n_motors, -7.0)
    obj = ctypes.c_double(-7.0)
    region = ctypes.c_int(-7)
    code = c.solve(
        None if g is None else g.ctypes.data,
        None if w is None else w.ctypes.data,
        alpha.ctypes.data if alpha_out else None,
        ctypes.addressof(obj),
        ctypes.addressof(region),
    )
    return code, alpha, obj.value, region.value


def test_bad_inputs_return_their_documented_codes(solvers):
    """Infinite goals, bad weights, nothing to fit and null pointers return their codes and write nothing."""
    ik, c, _ = solvers["finger_tree46"]
    n = c.n_shape
    good = ik.predict(0.5 * (ik.lower + ik.upper))
    code, alpha, obj, region = _one(c, good)
    assert code == 0 and region >= 0 and obj >= 0
    cases = {
        "inf goal": (np.r_[good[:-1], np.inf], None, -1),
        "-inf goal": (np.r_[-np.inf, good[1:]], None, -1),
        "negative weight": (good, np.r_[-1.0, np.ones(n - 1)], -2),
        "NaN weight": (good, np.r_[np.nan, np.ones(n - 1)], -2),
        "infinite weight": (good, np.r_[np.inf, np.ones(n - 1)], -2),
        "all NaN": (np.full(n, np.nan), None, -3),
        "zero weights": (good, np.zeros(n), -3),
        "weight only where NaN": (np.r_[np.nan, good[1:]], np.r_[1.0, np.zeros(n - 1)], -3),
        "null goal": (None, None, -4),
    }
    for what, (g, w, expected) in cases.items():
        code, alpha, obj, region = _one(c, g, w)
        assert code == expected, what
        assert np.all(alpha == -7.0) and obj == -7.0 and region == -7, what
    assert _one(c, good, alpha_out=False)[0] == -4


def test_batch_solves_each_row_as_a_single_call_and_counts_bad_rows(solvers):
    """softik_ik_solve_batch gives each row softik_ik_solve's answer and code, returns the bad rows' count, and takes NULL outputs."""
    ik, c, _ = solvers["p3_tree"]
    goals = goal_sets(ik, seed=9)["weighted"][0][0][:12].copy()
    weights = np.ones_like(goals)
    goals[3, 0], weights[5, 2], weights[7] = np.inf, -1.0, 0.0  # codes -1, -2, -3
    alpha, obj, region, res, codes = c.solve_batch(goals, weights)
    expected = [_one(c, g, w)[0] for g, w in zip(goals, weights, strict=True)]
    assert codes.tolist() == expected and sorted(set(expected) - {0, 1}) == [-3, -2, -1]
    for i in np.flatnonzero(codes >= 0):
        code, a, o, r = _one(c, goals[i], weights[i])
        assert np.array_equal(alpha[i], a) and obj[i] == o and region[i] == r
    bad = codes < 0
    assert np.all(np.isnan(alpha[bad])) and np.all(region[bad] == -1)
    g = np.ascontiguousarray(goals)
    w = np.ascontiguousarray(weights)
    a = np.empty((len(g), c.n_motors))
    assert c.batch(len(g), g.ctypes.data, w.ctypes.data, a.ctypes.data, *[None] * 4) == 3
    assert np.array_equal(a[~bad], alpha[~bad])
    assert c.batch(0, None, None, None, None, None, None, None) == 0


def test_a_nan_goal_entry_is_left_out_like_a_zero_weight(solvers):
    """A NaN entry gives the same answer as weight 0 on a finite value there."""
    ik, c, _ = solvers["p3_tree"]
    g = ik.predict(np.array([100.0, 200.0, 300.0])) + 1e-3
    nan_goal = g.copy()
    nan_goal[:3] = np.nan
    w = np.ones(c.n_shape)
    w[:3] = 0.0
    a1, o1, r1, *_ = c.solve_batch(nan_goal[None])
    a2, o2, r2, *_ = c.solve_batch(g[None] + np.r_[5.0, 5.0, 5.0, np.zeros(6)], w[None])
    assert np.array_equal(a1, a2) and np.array_equal(o1, o2) and np.array_equal(r1, r2)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_c_predict_equals_the_numpy_model(solvers, name):
    """softik_ik_predict gives numpy's prediction, inside the box and beyond it, to 1e-12 m."""
    ik, c, _ = solvers[name]
    rng = np.random.default_rng(3)
    span = ik.upper - ik.lower
    alpha = rng.uniform(ik.lower - 0.3 * span, ik.upper + 0.3 * span, (300, ik.n_motors))
    alpha[:50] = ik.model.partition.boxes[rng.integers(0, ik.model.n_regions, 50), :, 0]  # corners
    shape = np.empty(c.n_shape)
    for a in alpha:
        a = np.ascontiguousarray(a)
        c.predict(a.ctypes.data, shape.ctypes.data)
        np.testing.assert_allclose(shape, ik.predict(a), rtol=0, atol=1e-12)


def _compile(argv, cwd):
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, check=False)


@pytest.mark.parametrize("name", ["finger_tree46", "p3_grid"])
def test_generated_code_compiles_warning_free_as_c99_and_cpp(bundles, tmp_path, name):
    """The .c compiles with -std=c99 -Wall -Wextra -Werror -pedantic, as C++ too, in double and float; C++ links it."""
    src = c_solver_source(bundles[name])
    (tmp_path / HEADER).write_text(src.header)
    (tmp_path / SOURCE).write_text(src.source)
    cc = find_compiler()
    strict = ["-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-c"]
    for real in ([], ["-DSOFTIK_REAL=float"]):
        out = _compile([*cc, "-std=c99", *strict, *real, SOURCE, "-o", "c.o"], tmp_path)
        assert out.returncode == 0, out.stderr
        out = _compile(["g++", "-x", "c++", *strict, *real, SOURCE, "-o", "cpp.o"], tmp_path)
        assert out.returncode == 0, out.stderr
    (tmp_path / "main.cpp").write_text(
        '#include "softik_ik.h"\n#include <cstdio>\n'
        "int main() { softik_real g[SOFTIK_N] = {0}, a[SOFTIK_P]; double o; int r;\n"
        "  g[SOFTIK_N - 1] = 0.1;\n"
        "  int code = softik_ik_solve(g, 0, a, &o, &r);\n"
        '  std::printf("%d %d\\n", code, r); return code < 0; }\n'
    )
    out = _compile([*cc, "-std=c99", *strict, SOURCE, "-o", "c.o"], tmp_path)
    assert out.returncode == 0, out.stderr
    out = _compile(["g++", "-Wall", "-Werror", "main.cpp", "c.o", "-lm", "-o", "main"], tmp_path)
    assert out.returncode == 0, out.stderr
    run = subprocess.run([str(tmp_path / "main")], capture_output=True, text=True, check=False)
    assert run.returncode == 0 and run.stdout.split()[0] in ("0", "1")


def _cross_source(bundle, folder, compiler: str, install: str):
    """The bundle's generated files written into ``folder`` and the cross compiler's path (else skip)."""
    cc = shutil.which(compiler)
    if cc is None:
        pytest.skip(f"{compiler} not installed ({install})")
    src = c_solver_source(bundle)
    (folder / HEADER).write_text(src.header)
    (folder / SOURCE).write_text(src.source)
    return cc, src


def test_float_build_needs_no_double_arithmetic_on_a_single_precision_fpu(bundles, tmp_path):
    """Built for a Cortex-M4F (make boards' toolchain), the float solver calls no soft-double routine and no double libm."""
    cc, _ = _cross_source(
        bundles["finger_tree46"], tmp_path, "arm-none-eabi-gcc", "make board-toolchains"
    )
    m4f = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]
    flags = ["-std=c99", "-Os", "-Wall", "-Wextra", "-Werror", "-pedantic", "--specs=nano.specs"]
    out = _compile([cc, *flags, *m4f, "-DSOFTIK_REAL=float", "-c", SOURCE, "-o", "m4f.o"], tmp_path)
    assert out.returncode == 0, out.stderr
    nm = subprocess.run(
        ["arm-none-eabi-nm", "-u", "m4f.o"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    )
    undefined = set(nm.stdout.split()) - {"U"}
    assert "sqrtf" in undefined
    assert not {u for u in undefined if u.startswith("__aeabi_d") or u in ("sqrt", "fabs")}


def test_the_object_needs_only_libm_and_keeps_no_mutable_state(bundles, tmp_path):
    """Compiled, softik_ik.c calls nothing but libm's sqrt/sqrtf (and the compiler's memcpy) and defines no writable data, in double and float."""
    src = c_solver_source(bundles["p3_tree"])
    (tmp_path / HEADER).write_text(src.header)
    (tmp_path / SOURCE).write_text(src.source)
    for real in ([], ["-DSOFTIK_REAL=float"]):
        out = _compile(
            [*find_compiler(), "-std=c99", "-O2", *real, "-c", SOURCE, "-o", "s.o"], tmp_path
        )
        assert out.returncode == 0, out.stderr
        nm = subprocess.run(["nm", "s.o"], cwd=tmp_path, capture_output=True, text=True, check=True)
        rows = [line.split() for line in nm.stdout.splitlines()]
        undefined = {r[1] for r in rows if r[0] == "U"}
        # gcc may turn an array-copy loop into memcpy (it needs memcpy/memset even freestanding)
        assert undefined - {"memcpy", "memset"} <= {"sqrt", "sqrtf"} and undefined
        assert not [r for r in rows if len(r) == 3 and r[1] in "BbDdCGgSs"]  # no .data/.bss
        assert {r[2] for r in rows if len(r) == 3 and r[1] == "T"} == {
            "softik_ik_solve",
            "softik_ik_predict",
            "softik_ik_solve_batch",
        }


GRIDS = {4: (2, 1, 2, 2), 5: (2, 1, 2, 1, 2), 6: (2, 1, 2, 1, 1, 2), 8: (2, 1, 1, 1, 1, 1, 1, 2)}
"""Grid regions per motor of the P-motor tests (few at large P: 3^P faces per region)."""


@pytest.mark.parametrize("p", [1, 4, 5, 6, 8])
def test_c_solver_answers_as_numpy_for_one_to_eight_motors(tmp_path, cache, p):
    """With P = 1 (tree) and P = 4, 5, 6, 8 (grid, face enumeration; 8 is the most the C export takes) the C solver gives numpy's objectives and, where unique, its α."""
    from tests.problems import finger_data

    rng = np.random.default_rng(p)
    data = finger_data(p, rng)
    cfg = (
        FitConfig(order=1, partition="tree", regions=5)
        if p == 1
        else FitConfig(order=1, partition="grid", grid_shape=GRIDS[p])
    )
    fit_model(data, cfg).save(tmp_path / "m.model.npz", {"fit": cfg.to_json()})
    export_bundle(tmp_path / "m.model.npz", tmp_path / "m.npz")
    ik, c = (
        IKBundle.load(tmp_path / "m.npz"),
        CSolver.for_source(c_solver_source(tmp_path / "m.npz")),
    )
    goals = ik.predict(rng.uniform(-100.0, 1100.0, (300, p))) + rng.normal(
        scale=2e-3, size=(300, 9)
    )
    goals[:100, :6] = np.nan  # tip only
    ref = ik.solve_batch(goals)
    a, obj, region, _, codes = c.solve_batch(goals)
    assert np.all(codes >= 0)
    assert np.all(np.abs(obj - ref.objective) <= OBJ_REL * np.maximum(ref.objective, OBJ_FLOOR))
    same = region == ref.region
    full = np.arange(300) >= 100  # a tip goal leaves P >= 4 under-determined: any optimum (and
    # with P >= 6 many regions reach the tip exactly: any region) will do
    steps = 1e-6 if p <= 6 else 1e-5  # eight motors on nine coordinates: κ(J) of 10⁴ and more
    assert same[full].mean() > 0.9 and np.all(np.abs(a - ref.alpha)[same & full] <= steps)
    for i in range(300):  # C's α gives C's objective in numpy's model of C's region
        again = _objective_in(ik, a[i], int(region[i]), goals[i], None)
        assert abs(again - obj[i]) <= OBJ_REL * max(obj[i], OBJ_FLOOR)


def test_c_export_refuses_more_than_eight_motors(tmp_path):
    """A nine-motor bundle is refused in one line naming the limit."""
    from pipeline.models.fit import FitData

    rng = np.random.default_rng(0)
    alpha = rng.uniform(0.0, 100.0, (200, 9))
    shapes = np.tile(alpha[:, :1] * 1e-4, (1, 9)) + alpha @ rng.normal(size=(9, 9)) * 1e-5
    data = FitData(alpha, shapes, shapes[0], np.zeros(9), np.full(9, 100.0), np.arange(3))
    cfg = FitConfig(order=1, partition="tree", regions=2)
    fit_model(data, cfg).save(tmp_path / "m.model.npz", {"fit": cfg.to_json()})
    export_bundle(tmp_path / "m.model.npz", tmp_path / "m.npz")
    with pytest.raises(CSolverError, match="1 to 8 motors; this bundle has 9") as info:
        c_solver_source(tmp_path / "m.npz")
    assert "\n" not in str(info.value)


def test_avr_build_refuses_tables_that_memcpy_p_cannot_read(bundles, tmp_path):
    """For AVR the tables' counted bytes are their flash size, and a bundle over the limit is an #error naming the fix."""
    avr, src = _cross_source(bundles["finger_tree46"], tmp_path, "avr-gcc", "make avr-toolchain")
    counted = int(re.search(r"SOFTIK_AVR_TABLE_BYTES_ (\d+)L", src.source).group(1))
    argv = [avr, "-mmcu=atmega2560", "-std=c99", "-Os", "-Wall", "-Wextra", "-Werror", "-c", SOURCE]
    out = _compile([*argv, "-o", "s.o"], tmp_path)
    assert out.returncode == 0, out.stderr
    size = subprocess.run(["avr-size", "-A", "s.o"], cwd=tmp_path, capture_output=True, text=True)
    assert f".progmem.data {counted} " in " ".join(size.stdout.split()) + " "
    out = _compile([*argv, f"-DSOFTIK_AVR_TABLE_LIMIT={counted - 1}L", "-o", "t.o"], tmp_path)
    assert out.returncode != 0 and "export a bundle with fewer regions" in out.stderr


def test_a_header_of_another_export_does_not_compile(bundles, tmp_path):
    """softik_ik.c refuses to compile beside the softik_ik.h of another bundle."""
    a, b = c_solver_source(bundles["finger_tree46"]), c_solver_source(bundles["finger_grid"])
    (tmp_path / HEADER).write_text(b.header)
    (tmp_path / SOURCE).write_text(a.source)
    out = _compile([*find_compiler(), "-std=c99", "-c", SOURCE, "-o", "x.o"], tmp_path)
    assert out.returncode != 0
    assert "was not written with this softik_ik.c" in out.stderr


def test_c_export_refuses_higher_order_and_kmeans_bundles(tmp_path, finger_data):
    """Only first-order grid and tree bundles get a C solver; others are refused in one line."""
    from tests.csolver_problems import finger_data as load

    data = load(finger_data)
    for name, cfg, words in [
        ("kmeans", FitConfig(order=1, partition="kmeans", regions=6), "box regions"),
        ("cubic", FitConfig(order=3, partition="grid", grid_shape=(2, 2)), "first-order"),
    ]:
        fit_model(data, cfg).save(tmp_path / f"{name}.model.npz", {"fit": cfg.to_json()})
        export_bundle(tmp_path / f"{name}.model.npz", tmp_path / f"{name}.npz")
        with pytest.raises(CSolverError, match=words) as info:
            c_solver_source(tmp_path / f"{name}.npz")
        assert "\n" not in str(info.value)


def test_bundle_with_backend_c_solves_as_numpy(bundles, cache):
    """IKBundle.load(backend='c') answers solve, solve_tip, solve_batch and round_steps as numpy does."""
    path = bundles["finger_tree46"]
    ik_np, ik_c = IKBundle.load(path), IKBundle.load(path, backend="c")
    assert (ik_np.backend, ik_c.backend) == ("numpy", "c")
    goals = goal_sets(ik_np, seed=5)["full"][0][0][:50]
    for g in goals:
        a, b = ik_np.solve(g), ik_c.solve(g)
        assert a.region == b.region and a.status is b.status
        np.testing.assert_allclose(b.alpha, a.alpha, rtol=0, atol=1e-6)
        np.testing.assert_allclose(b.residual_mm, a.residual_mm, rtol=0, atol=1e-6)
        assert abs(a.objective - b.objective) <= OBJ_REL * max(a.objective, OBJ_FLOOR)
    tip = goals[0][-3:]
    a, b = ik_np.solve_tip(tip, round_steps=True), ik_c.solve_tip(tip, round_steps=True)
    assert np.array_equal(a.alpha, b.alpha) and b.rounded
    np.testing.assert_array_equal(a.residual_mm, b.residual_mm)
    w = np.linspace(0.5, 2.0, goals.shape[1])
    ra, rb = ik_np.solve_batch(goals, w), ik_c.solve_batch(goals, w)
    np.testing.assert_allclose(rb.alpha, ra.alpha, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(rb.status, ra.status)
    assert rb[3].region == ra[3].region
    with pytest.raises(IKError, match="unknown backend"):
        IKBundle.load(path, backend="fortran")


def test_backend_c_without_a_compiler_says_so_in_one_line(bundles, monkeypatch, tmp_path):
    """With no C compiler, backend='c' raises one CSolverError naming the fix."""
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("SOFTIK_CACHE_DIR", str(tmp_path / "cache"))
    with pytest.raises(CSolverError, match="no C compiler found") as info:
        IKBundle.load(bundles["p3_tree"], backend="c")
    assert "\n" not in str(info.value)


def test_concurrent_builds_share_one_cached_library(bundles, monkeypatch, tmp_path):
    """Four threads building the same solver into an empty cache all get the same loadable library."""
    monkeypatch.setenv("SOFTIK_CACHE_DIR", str(tmp_path / "cache"))
    src = c_solver_source(bundles["p3_grid"])
    paths, errors = [], []

    def build():
        try:
            paths.append(build_library(src))
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=build) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(set(paths)) == 1
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == [paths[0].name]
    mtime = paths[0].stat().st_mtime_ns
    assert build_library(src) == paths[0] and paths[0].stat().st_mtime_ns == mtime
    CSolver(paths[0], src.n_motors, src.n_shape)


def _export_c(params_file, model, bundle, folder) -> int:
    from pipeline.cli import run

    argv = ["--params", str(params_file), "export", "--model", str(model), "--out", str(bundle)]
    return run([*argv, "--c", str(folder)])


def test_export_cli_writes_the_c_solver_once_and_never_over_foreign_files(
    bundles, params_file, tmp_path, capsys
):
    """`softik export --c DIR` writes softik_ik.h/.c, then finds them up to date, and refuses a foreign file."""
    model = bundles["finger_tree46"].with_name("finger_tree46.model.npz")
    folder = tmp_path / "sketch"
    assert _export_c(params_file, model, tmp_path / "b.npz", folder) == 0
    assert "wrote" in capsys.readouterr().out
    header, source = (folder / HEADER).read_text(), (folder / SOURCE).read_text()
    assert header == c_solver_source(tmp_path / "b.npz").header
    assert "#define SOFTIK_R 46" in header and "#define SOFTIK_P 2" in header
    for doc in ("motor positions alpha in steps", "goals in metres", "Shape-vector order"):
        assert doc in header  # the header documents units and the shape-vector order
    assert 'extern "C" {' in header
    assert _export_c(params_file, model, tmp_path / "b.npz", folder) == 0
    assert "is up to date" in capsys.readouterr().out.splitlines()[-1]
    (folder / HEADER).write_text("/* my own header */\n")
    assert _export_c(params_file, model, tmp_path / "b.npz", folder) == 1
    err = capsys.readouterr().err.strip()
    assert "was not written by softik export" in err and len(err.splitlines()) == 1
    assert (folder / HEADER).read_text() == "/* my own header */\n"
    assert (folder / SOURCE).read_text() == source
    assert sorted(p.name for p in folder.iterdir()) == sorted([HEADER, SOURCE])
