"""The IK solvers: exact box and polytope solvers against OSQP and scipy references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear, minimize

from pipeline.errors import IKError
from pipeline.ik import RegionIK, solve_region_ik
from pipeline.ik.osqp_backend import solve_qp_osqp
from pipeline.runtime.boxqp import solve_box_qp
from pipeline.runtime.first_order import (
    build_first_order,
    solve_first_order,
    solve_one,
    solve_regions,
)
from pipeline.runtime.polytope import PolytopeRegions, solve_polytope_qp, solve_polytope_regions
from tests.problems import random_polytope, random_regions, steps_scaled_regions

SEEDS = settings(max_examples=25, derandomize=True, deadline=None)


def lsq_reference(J, c, lo, hi, goal, w):
    """Each region's optimum by scipy's BVLS, and the best region."""
    sw = np.sqrt(w)
    xs, objs = [], []
    for r in range(J.shape[0]):
        res = lsq_linear(
            sw[:, None] * J[r], sw * (goal - c[r]), bounds=(lo[r], hi[r]), method="bvls", tol=1e-15
        )
        e = J[r] @ res.x + c[r] - goal
        xs.append(res.x)
        objs.append(0.5 * e @ (w * e))
    k = int(np.argmin(objs))
    return xs[k], objs[k], k


@SEEDS
@given(seed=st.integers(0, 10_000), p=st.sampled_from([1, 2, 3, 5]))
def test_exact_first_order_matches_lsq_linear(seed, p):
    """The exact solver's α, objective and region equal scipy BVLS's on random box problems."""
    pb = random_regions(seed, p=p)
    prob = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"], pb["weights"])
    sol = solve_first_order(prob, pb["goal"])
    x, obj, k = lsq_reference(pb["J"], pb["c"], pb["lo"], pb["hi"], pb["goal"], pb["weights"])
    assert sol.region[0] == k
    np.testing.assert_allclose(sol.alpha[0], x, atol=1e-8)
    assert abs(sol.objective[0] - obj) <= 1e-9 * max(1.0, obj)


@SEEDS
@given(seed=st.integers(0, 10_000), p=st.sampled_from([1, 2, 3]))
def test_exact_and_osqp_agree(seed, p):
    """The exact and OSQP backends agree to 1e-6 in α and objective; both match lsq_linear."""
    pb = random_regions(seed, p=p, r=4)
    problem = RegionIK(pb["J"], pb["c"], pb["lo"], pb["hi"])
    exact = solve_region_ik(problem, pb["goal"], pb["weights"], backend="exact")
    osqp = solve_region_ik(problem, pb["goal"], pb["weights"], backend="osqp")
    x, obj, _ = lsq_reference(pb["J"], pb["c"], pb["lo"], pb["hi"], pb["goal"], pb["weights"])
    np.testing.assert_allclose(exact.region_alpha, osqp.region_alpha, atol=1e-6)
    np.testing.assert_allclose(exact.region_objective, osqp.region_objective, atol=1e-6, rtol=1e-6)
    np.testing.assert_allclose(osqp.alpha, x, atol=1e-6)
    assert abs(osqp.objective - obj) <= 1e-6 * max(1.0, obj)


@pytest.mark.parametrize("method", ["enumerate", "active_set"])
@pytest.mark.parametrize("p", [1, 2, 3, 4])
def test_box_qp_methods_match_bvls(method, p):
    """Face enumeration and the active-set method both give BVLS's minimiser."""
    pb = random_regions(p, p=p, r=12, n=p + 2)
    prob = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"])
    f = prob.k - prob.M @ pb["goal"]
    sol = solve_box_qp(prob.H, f, prob.lo, prob.hi, method=method)
    assert sol.converged.all()
    for r in range(12):
        ref = lsq_linear(
            pb["J"][r],
            pb["goal"] - pb["c"][r],
            bounds=(pb["lo"][r], pb["hi"][r]),
            method="bvls",
            tol=1e-15,
        )
        np.testing.assert_allclose(sol.x[r], ref.x, atol=1e-8)


def test_rank_deficient_regions_still_exact():
    """A region whose Jacobian has rank < P (one observed coordinate) still gets its optimum."""
    pb = random_regions(3, p=3, r=5)
    w = np.zeros(9)
    w[4] = 1.0
    prob = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"], w)
    _, obj = solve_regions(prob, pb["goal"])
    for r in range(5):
        ref = lsq_linear(
            pb["J"][r][4:5],
            pb["goal"][4:5] - pb["c"][r][4:5],
            bounds=(pb["lo"][r], pb["hi"][r]),
            method="bvls",
        )
        assert abs(obj[r] - ref.cost) <= 1e-12 + 1e-9 * obj[r]  # cost = ½‖residual‖²


def test_own_prediction_returns_alpha0():
    """A goal made from the model's own prediction at α0 returns α0 and a zero objective."""
    pb = steps_scaled_regions(0)
    prob = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"])
    rng = np.random.default_rng(5)
    for r in rng.choice(40, 10, replace=False):
        a0 = rng.uniform(pb["lo"][r], pb["hi"][r])
        alpha, region, resid, obj = solve_one(prob, pb["J"][r] @ a0 + pb["c"][r])
        assert obj < 1e-20
        np.testing.assert_allclose(alpha, a0, atol=1e-6)


def test_reported_objective_is_the_models():
    """Re-evaluating the model at the returned α reproduces the reported objective and residual."""
    pb = steps_scaled_regions(1)
    prob = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"])
    goals = np.random.default_rng(2).normal(scale=0.05, size=(50, 9))
    sol = solve_first_order(prob, goals)
    e = np.einsum("bnp,bp->bn", pb["J"][sol.region], sol.alpha) + pb["c"][sol.region] - goals
    np.testing.assert_allclose(sol.residual, e, atol=1e-15)
    np.testing.assert_allclose(sol.objective, 0.5 * np.sum(e * e, axis=1), rtol=1e-12)
    assert np.all(sol.alpha >= pb["lo"][sol.region]) and np.all(sol.alpha <= pb["hi"][sol.region])


@pytest.mark.parametrize("regions, count", [(40, 1100), (600, 250)])
def test_batch_equals_single_goal_solves(regions, count):
    """Solving a batch (across chunk boundaries, shorter chunks for many regions) = single solves."""
    pb = steps_scaled_regions(3, r=regions)
    prob = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"])
    goals = np.random.default_rng(4).normal(scale=0.05, size=(count, 9))
    batch = solve_first_order(prob, goals)
    for b in range(0, count, 23):
        alpha, region, _, obj = solve_one(prob, goals[b])
        assert region == batch.region[b] and obj == pytest.approx(batch.objective[b], rel=1e-12)
        np.testing.assert_allclose(alpha, batch.alpha[b], atol=1e-9)


def test_batch_of_far_goals_matches_bvls_goal_by_goal():
    """A batch whose goals no region reaches (every region clamped) equals BVLS per goal."""
    pb = steps_scaled_regions(8, r=46, n=18)
    prob = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"])
    goals = np.random.default_rng(9).normal(scale=0.05, size=(300, 18))
    batch = solve_first_order(prob, goals)
    ones = np.ones(18)
    for b in range(0, 300, 23):
        x, obj, k = lsq_reference(pb["J"], pb["c"], pb["lo"], pb["hi"], goals[b], ones)
        assert batch.region[b] == k
        np.testing.assert_allclose(batch.alpha[b], x, atol=1e-8)
        assert abs(batch.objective[b] - obj) <= 1e-9 * max(1.0, obj)


@pytest.mark.parametrize("correlation", [0.0, 0.9, 0.999])
def test_two_motor_closed_form_is_exact_in_every_case(correlation):
    """P = 2 closed form = BVLS with u inside, one axis out, both out, on correlated motors."""
    from pipeline.runtime._plane import PlaneWork, _values, solve_plane

    rng = np.random.default_rng(int(correlation * 1000))
    cases = set()
    for _ in range(60):
        base = rng.normal(size=(12, 2))
        base[:, 1] = correlation * base[:, 0] + np.sqrt(1 - correlation**2) * base[:, 1]
        J, c = base[None] * rng.uniform(0.5, 2.0), rng.normal(size=(1, 12))
        lo, hi = np.array([[-1.0, -0.5]]), np.array([[0.5, 1.0]])
        prob = build_first_order(J, c, lo, hi)
        goals = (
            J[0] @ rng.uniform(-3.0, 3.0, (2, 8)) + c[0][:, None] + 0.1 * rng.normal(size=(12, 8))
        )
        goals = goals.T
        u = np.linalg.lstsq(J[0], (goals - c[0]).T, rcond=None)[0].T  # unconstrained minimisers
        out = (u < lo) | (u > hi)
        cases.update(out.sum(axis=1).tolist())
        batch, _ = solve_plane(prob.plane, goals)
        total = _values(prob.plane, goals, PlaneWork(1, len(goals)))[3][:, 0] + 0.5 * np.sum(
            goals * goals, axis=1
        )
        for b, g in enumerate(goals):
            x, obj, _ = lsq_reference(J, c, lo, hi, g, np.ones(12))
            np.testing.assert_allclose(batch[b], x, atol=1e-9)
            assert total[b] == pytest.approx(obj, rel=1e-9, abs=1e-12)  # picks the region
            np.testing.assert_allclose(solve_plane(prob.plane, g)[0], x, atol=1e-9)
    assert cases == {0, 1, 2}  # every case was exercised


def test_outside_workspace_gives_closest_reachable():
    """A goal no region reaches returns the exact closest reachable α with a positive objective."""
    pb = steps_scaled_regions(6)
    prob = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"])
    goal = np.full(9, 5.0)
    alpha, region, _, obj = solve_one(prob, goal)
    x, ref, k = lsq_reference(pb["J"], pb["c"], pb["lo"], pb["hi"], goal, np.ones(9))
    assert obj > 1.0 and region == k and obj == pytest.approx(ref, rel=1e-12)
    np.testing.assert_allclose(alpha, x, atol=1e-6)


def test_masked_goal_equals_zero_weights():
    """NaN-masked coordinates behave exactly like zero weights, cached per mask."""
    pb = steps_scaled_regions(7)
    prob = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"])
    observed = np.zeros(9, dtype=bool)
    observed[6:] = True
    masked = prob.masked(observed)
    assert prob.masked(observed) is masked
    goal = np.random.default_rng(0).normal(scale=0.05, size=9)
    direct = build_first_order(pb["J"], pb["c"], pb["lo"], pb["hi"], observed.astype(float))
    a = solve_first_order(masked, np.where(observed, goal, np.nan))
    b = solve_first_order(direct, goal)
    np.testing.assert_allclose(a.alpha, b.alpha, atol=1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_polytope_qp_matches_osqp_and_slsqp(seed):
    """The exact polytope QP solver agrees with OSQP and with SLSQP (an independent reference)."""
    H, f, A, b = random_polytope(seed, p=2 + seed % 3)
    sol = solve_polytope_qp(H, f, A, b)
    assert sol.converged and np.all(A @ sol.x <= b + 1e-9)
    p = f.shape[0]
    ref = minimize(
        lambda x: 0.5 * x @ H @ x + f @ x,
        np.zeros(p),
        jac=lambda x: H @ x + f,
        constraints=[{"type": "ineq", "fun": lambda x: b - A @ x, "jac": lambda x: -A}],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 1000},
    )
    assert sol.value <= ref.fun + 1e-7
    x_osqp, v_osqp = solve_qp_osqp(H, f, -np.ones(p), np.ones(p), A[2 * p :], b[2 * p :])
    assert abs(sol.value - v_osqp) <= 1e-6
    if np.linalg.matrix_rank(H) == p:  # unique minimiser
        np.testing.assert_allclose(sol.x, x_osqp, atol=1e-6)


def test_polytope_solver_solves_linear_programs():
    """With H = 0 the active-set method solves an LP (used for cell bounding boxes)."""
    A = np.vstack([np.eye(2), -np.eye(2), [[1.0, 1.0]]])
    b = np.array([1.0, 1.0, 1.0, 1.0, 1.5])
    sol = solve_polytope_qp(np.zeros((2, 2)), np.array([-1.0, -2.0]), A, b)
    np.testing.assert_allclose(sol.x, [0.5, 1.0], atol=1e-12)


def test_empty_polytope_is_an_ik_error():
    """An empty polytope raises IKError, not an assert."""
    A = np.array([[1.0], [-1.0]])
    with pytest.raises(IKError, match="empty"):
        solve_polytope_qp(np.eye(1), np.zeros(1), A, np.array([-1.0, -1.0]))


def test_coupled_limits_exact_matches_osqp():
    """General coupling constraints C α ≤ d: the exact and OSQP backends agree."""
    pb = random_regions(11, p=3, r=4)
    C = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 0.0]])
    d = np.array([0.2, 0.1])
    problem = RegionIK(pb["J"], pb["c"], pb["lo"], pb["hi"], C=C, d=d)
    exact = solve_region_ik(problem, pb["goal"], backend="exact")
    osqp = solve_region_ik(problem, pb["goal"], backend="osqp")
    feasible = np.isfinite(exact.region_objective)
    np.testing.assert_allclose(
        exact.region_objective[feasible], osqp.region_objective[feasible], atol=1e-6
    )
    assert np.all(C @ exact.alpha <= d + 1e-9)
    assert exact.region == osqp.region


def test_polytope_regions_branch_and_bound_is_exact():
    """Polytope regions solved by branch and bound equal a solve of every region."""
    rng = np.random.default_rng(8)
    r, n, p = 6, 6, 2
    centres = rng.uniform(-1, 1, (r, p))
    eye = np.eye(p)
    A = np.zeros((r, r - 1 + 2 * p, p))
    b = np.zeros((r, r - 1 + 2 * p))
    for k in range(r):
        others = [q for q in range(r) if q != k]
        A[k, : r - 1] = 2 * (centres[others] - centres[k])
        b[k, : r - 1] = np.sum(centres[others] ** 2, axis=1) - np.sum(centres[k] ** 2)
        A[k, r - 1 :] = np.vstack([eye, -eye])
        b[k, r - 1 :] = 1.0
    J, c = rng.normal(size=(r, n, p)), rng.normal(size=(r, n))
    regions = PolytopeRegions(J, c, A, b, -np.ones((r, p)), np.ones((r, p)), centres)
    for _ in range(5):
        goal = rng.normal(size=n)
        sol = solve_polytope_regions(regions, goal)
        every = solve_region_ik(
            RegionIK(J, c, -np.ones((r, p)), np.ones((r, p)), A=A, b=b), goal, backend="osqp"
        )
        assert sol.region == every.region and sol.objective == pytest.approx(
            every.objective, abs=1e-9
        )


def test_levenberg_marquardt_recovers_alpha_on_a_quadratic_model():
    """Projected LM on a second-order model returns α0 for its own prediction, and stays in the box."""
    from pipeline.runtime.higher_order import refine

    rng = np.random.default_rng(9)
    J, Q = rng.normal(size=(9, 2)), 0.3 * rng.normal(size=(9, 2, 2))
    Q = Q + np.swapaxes(Q, 1, 2)

    def predict(a):
        return J @ a + 0.5 * np.einsum("npq,p,q->n", Q, a, a)

    def jacobian(a):
        return J + np.einsum("npq,q->np", Q, a)

    a0 = np.array([0.3, -0.4])
    start = a0 + np.array([0.2, 0.1])
    box = (np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    out = refine(predict, jacobian, predict(a0), start, box=box)
    assert out.converged and out.objective < 1e-20
    np.testing.assert_allclose(out.alpha, a0, atol=1e-8)
    far = refine(predict, jacobian, predict(np.array([3.0, 3.0])), start, box=box)
    assert np.all(far.alpha <= 1.0) and far.objective > 0
    ref = minimize(
        lambda a: 0.5 * np.sum((predict(a) - predict(np.array([3.0, 3.0]))) ** 2),
        far.alpha,
        bounds=list(zip(*box, strict=True)),
        method="L-BFGS-B",
        options={"ftol": 1e-15, "gtol": 1e-12},
    )
    assert far.objective <= ref.fun + 1e-9


@pytest.mark.parametrize("p", [1, 2, 3, 5])
def test_positive_definite_box_qp_matches_bvls(p):
    """The single-problem active-set path used by LM steps gives BVLS's minimiser."""
    from pipeline.runtime.boxqp import solve_box_qp_pd

    rng = np.random.default_rng(p)
    for _ in range(20):
        J = rng.normal(size=(p + 3, p))
        y = 3.0 * rng.normal(size=p + 3)
        lo = rng.uniform(-1, 0, p)
        hi = lo + rng.uniform(0.1, 1, p)
        x = solve_box_qp_pd(J.T @ J, -J.T @ y, lo, hi)
        ref = lsq_linear(J, y, bounds=(lo, hi), method="bvls", tol=1e-15)
        np.testing.assert_allclose(x, ref.x, atol=1e-9)


@pytest.mark.parametrize("backend", ["exact", "osqp"])
@pytest.mark.parametrize(
    "goal, match",
    [
        (np.zeros(5), "9 entries"),
        (np.full(9, np.nan), "no finite entry"),
        (np.r_[np.zeros(8), -np.inf], "infinite"),
    ],
)
def test_every_backend_refuses_bad_goals(backend, goal, match):
    """Wrong length, all-NaN and infinite goals raise BadGoalError from every backend."""
    from pipeline.errors import BadGoalError

    pb = random_regions(0)
    with pytest.raises(BadGoalError, match=match):
        solve_region_ik(RegionIK(pb["J"], pb["c"], pb["lo"], pb["hi"]), goal, backend=backend)


def test_nan_goal_entries_are_ignored_by_every_backend():
    """A goal with NaN entries is solved on the remaining coordinates, the same by both backends."""
    pb = random_regions(4, r=3)
    goal = pb["goal"].copy()
    goal[:3] = np.nan
    problem = RegionIK(pb["J"], pb["c"], pb["lo"], pb["hi"])
    exact = solve_region_ik(problem, goal, backend="exact")
    osqp = solve_region_ik(problem, goal, backend="osqp")
    x, obj, _ = lsq_reference(
        pb["J"][:, 3:], pb["c"][:, 3:], pb["lo"], pb["hi"], goal[3:], np.ones(6)
    )
    np.testing.assert_allclose(exact.alpha, x, atol=1e-8)
    assert exact.objective == pytest.approx(obj, rel=1e-9) and osqp.objective == pytest.approx(
        obj, rel=1e-6
    )


def test_kmeans_cell_bounding_boxes_match_linprog():
    """Each k-means cell's bounding box (exact LPs by the active-set solver) equals scipy linprog's."""
    from scipy.optimize import linprog

    from pipeline.runtime.partition import Partition, voronoi_cells
    from pipeline.runtime.regions import region_constraints

    rng = np.random.default_rng(12)
    lower, upper = np.array([0.0, 0.0]), np.array([450.0, 1500.0])
    centres = rng.uniform(-0.9, 0.9, (7, 2))
    cell_a, cell_b, rows = voronoi_cells(centres, lower, upper)
    boxes = np.broadcast_to(np.stack([lower, upper], axis=1), (7, 2, 2)).copy()
    part = Partition(
        "kmeans", lower, upper, boxes, centres=centres, cell_A=cell_a, cell_b=cell_b, cell_rows=rows
    )
    k = region_constraints(part)
    for r in range(7):
        for i in range(2):
            cost = np.eye(2)[i]
            lo = linprog(cost, A_ub=k.A[r], b_ub=k.b[r], bounds=[(None, None)] * 2).fun
            hi = -linprog(-cost, A_ub=k.A[r], b_ub=k.b[r], bounds=[(None, None)] * 2).fun
            assert k.lo[r, i] == pytest.approx(lo, abs=1e-7) and k.hi[r, i] == pytest.approx(
                hi, abs=1e-7
            )
        assert np.all(k.A[r] @ k.interior[r] <= k.b[r] + 1e-9)
