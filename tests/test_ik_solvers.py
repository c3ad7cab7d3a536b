"""The IK kernels and dispatcher: every kernel against scipy's BVLS, OSQP and SLSQP references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear, minimize

from pipeline.errors import IKError
from pipeline.runtime.dispatch import build_problem, solve, solve_one
from pipeline.runtime.first_order import region_optima
from pipeline.runtime.kernels import box_qp_2, solve_box_qp, solve_polytope_qp
from tests.problems import (
    random_polytope,
    random_regions,
    smooth_regions,
    steps_scaled_regions,
)
from tests.reference_ik import RegionIK, bvls_regions, solve_osqp, solve_qp_osqp

SEEDS = settings(max_examples=25, derandomize=True, deadline=None)


@SEEDS
@given(seed=st.integers(0, 10_000), p=st.sampled_from([1, 2, 3, 5, 6]))
def test_exact_first_order_matches_lsq_linear(seed, p):
    """The dispatched kernel's α, objective and region equal scipy BVLS's on random box problems."""
    pb = random_regions(seed, p=p)
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"], pb["weights"])
    sol = solve(prob, pb["goal"])
    x, obj, k, _ = bvls_regions(pb["J"], pb["c"], pb["lo"], pb["hi"], pb["goal"], pb["weights"])
    assert sol.region[0] == k
    np.testing.assert_allclose(sol.alpha[0], x, atol=1e-8)
    assert abs(sol.objective[0] - obj) <= 1e-9 * max(1.0, obj)


@pytest.mark.parametrize(("p", "r", "count"), [(3, 8, 1500), (4, 8, 1500), (4, 40, 300)])
def test_screen_is_exact_on_thousands_of_goals(p, r, count):
    """P = 3 and 4: single and batch solves equal BVLS in every region on 1500 goals, near and
    far (and with 40 regions, whose loose bounds take several rounds of exact solves)."""
    pb = smooth_regions(p, r=r, count=count)
    J, c, lo, hi = pb["J"], pb["c"], pb["lo"], pb["hi"]
    prob = build_problem(J, c, lo, hi)
    assert prob.kernel == "screen"
    goals = pb["goals"]
    batch = solve(prob, goals)
    worst = 0.0  # relative error, with 1e-20 m² of rounding allowed at the exact corners
    for b, g in enumerate(goals):
        _, ref, k, objs = bvls_regions(J, c, lo, hi, g)
        alpha, region, _, obj, ok = solve_one(prob, g)
        assert ok and objs[region] == pytest.approx(ref, rel=1e-9, abs=1e-18)
        assert batch.region[b] == region or objs[batch.region[b]] <= ref * (1 + 1e-9) + 1e-18
        assert np.all(alpha >= lo[region]) and np.all(alpha <= hi[region])
        err = max(abs(obj - ref), abs(batch.objective[b] - ref))
        worst = max(worst, (err - 1e-20) / ref)
    assert worst <= 1e-9


def test_screen_regions_agree_with_osqp():
    """Every region's own optimum (no winner taken) agrees with OSQP's to 1e-6."""
    pb = random_regions(7, p=3, r=4)
    problem = RegionIK(pb["J"], pb["c"], pb["lo"], pb["hi"])
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"], pb["weights"])
    x, obj = region_optima(prob, pb["goal"])
    ref = solve_osqp(problem, pb["goal"], pb["weights"])
    np.testing.assert_allclose(x, ref.region_alpha, atol=1e-6)
    np.testing.assert_allclose(obj, ref.region_objective, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("p", [1, 2, 3, 4, 6])
def test_box_qp_kernel_matches_bvls(p):
    """The box QP kernel (faces for P ≤ 5, active set beyond) gives BVLS's minimiser."""
    pb = random_regions(p, p=p, r=12, n=p + 2)
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"])
    f = prob.k - prob.M @ pb["goal"]
    sol = solve_box_qp(prob.H, f, prob.lo, prob.hi)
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


@pytest.mark.parametrize("p", [3, 4])
def test_rank_deficient_regions_still_exact(p):
    """Fewer observed coordinates than motors (H singular): the faces kernel is picked and exact."""
    pb = random_regions(3, p=p, r=5)
    w = np.zeros(9)
    w[4:6] = 1.0
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"], w)
    assert prob.kernel == "faces"
    _, obj = region_optima(prob, pb["goal"])
    for r in range(5):
        ref = lsq_linear(
            pb["J"][r][4:6], pb["goal"][4:6] - pb["c"][r][4:6], bounds=(pb["lo"][r], pb["hi"][r]),
            method="bvls", tol=1e-15,
        )  # fmt: skip
        assert abs(obj[r] - ref.cost) <= 1e-12 + 1e-9 * obj[r]  # cost = ½‖residual‖²


def test_own_prediction_returns_alpha0():
    """A goal made from the model's own prediction at α0 returns α0 and a zero objective."""
    pb = steps_scaled_regions(0)
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"])
    rng = np.random.default_rng(5)
    for r in rng.choice(40, 10, replace=False):
        a0 = rng.uniform(pb["lo"][r], pb["hi"][r])
        alpha, _, _, obj, _ = solve_one(prob, pb["J"][r] @ a0 + pb["c"][r])
        assert obj < 1e-20
        np.testing.assert_allclose(alpha, a0, atol=1e-6)


def test_reported_objective_is_the_models():
    """Re-evaluating the model at the returned α reproduces the reported objective and residual."""
    pb = steps_scaled_regions(1)
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"])
    goals = np.random.default_rng(2).normal(scale=0.05, size=(50, 9))
    sol = solve(prob, goals)
    e = np.einsum("bnp,bp->bn", pb["J"][sol.region], sol.alpha) + pb["c"][sol.region] - goals
    np.testing.assert_allclose(sol.residual, e, atol=1e-15)
    np.testing.assert_allclose(sol.objective, 0.5 * np.sum(e * e, axis=1), rtol=1e-12)
    assert np.all(sol.alpha >= pb["lo"][sol.region]) and np.all(sol.alpha <= pb["hi"][sol.region])


@pytest.mark.parametrize("regions, count, p", [(40, 1100, 2), (600, 250, 2), (30, 700, 3)])
def test_batch_equals_single_goal_solves(regions, count, p):
    """Solving a batch (across chunk boundaries, shorter chunks for many regions) = single solves."""
    if p == 2:
        pb = steps_scaled_regions(3, r=regions)
        goals = np.random.default_rng(4).normal(scale=0.05, size=(count, 9))
    else:
        pb = smooth_regions(p, r=regions, count=count)
        goals = pb["goals"]
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"])
    batch = solve(prob, goals)
    for b in range(0, count, 23):
        alpha, region, _, obj, _ = solve_one(prob, goals[b])
        assert region == batch.region[b] and obj == pytest.approx(batch.objective[b], rel=1e-12)
        np.testing.assert_allclose(alpha, batch.alpha[b], atol=1e-9)


def test_batch_of_far_goals_matches_bvls_goal_by_goal():
    """A batch whose goals no region reaches (every region clamped) equals BVLS per goal."""
    pb = steps_scaled_regions(8, r=46, n=18)
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"])
    goals = np.random.default_rng(9).normal(scale=0.05, size=(300, 18))
    batch = solve(prob, goals)
    for b in range(0, 300, 23):
        x, obj, k, _ = bvls_regions(pb["J"], pb["c"], pb["lo"], pb["hi"], goals[b])
        assert batch.region[b] == k
        np.testing.assert_allclose(batch.alpha[b], x, atol=1e-8)
        assert abs(batch.objective[b] - obj) <= 1e-9 * max(1.0, obj)


@pytest.mark.parametrize("correlation", [0.0, 0.9, 0.999])
def test_two_motor_closed_form_is_exact_in_every_case(correlation):
    """P = 2 closed form = BVLS with u inside, one axis out, both out, on correlated motors."""
    from pipeline.runtime.kernels.plane import PlaneWork, _values, solve_plane

    rng = np.random.default_rng(int(correlation * 1000))
    cases = set()
    for _ in range(60):
        base = rng.normal(size=(12, 2))
        base[:, 1] = correlation * base[:, 0] + np.sqrt(1 - correlation**2) * base[:, 1]
        J, c = base[None] * rng.uniform(0.5, 2.0), rng.normal(size=(1, 12))
        lo, hi = np.array([[-1.0, -0.5]]), np.array([[0.5, 1.0]])
        prob = build_problem(J, c, lo, hi)
        plane = prob.data[0]
        goals = (
            J[0] @ rng.uniform(-3.0, 3.0, (2, 8)) + c[0][:, None] + 0.1 * rng.normal(size=(12, 8))
        ).T
        u = np.linalg.lstsq(J[0], (goals - c[0]).T, rcond=None)[0].T  # unconstrained minimisers
        cases.update(((u < lo) | (u > hi)).sum(axis=1).tolist())
        batch, _ = solve_plane(plane, goals)
        total = _values(plane, goals, PlaneWork(1, len(goals)))[3][:, 0] + 0.5 * np.sum(
            goals * goals, axis=1
        )
        for b, g in enumerate(goals):
            x, obj, _, _ = bvls_regions(J, c, lo, hi, g)
            np.testing.assert_allclose(batch[b], x, atol=1e-9)
            assert total[b] == pytest.approx(obj, rel=1e-9, abs=1e-12)  # picks the region
            np.testing.assert_allclose(solve_plane(plane, g)[0], x, atol=1e-9)
            H, f = J[0].T @ J[0], J[0].T @ (c[0] - g)
            one = box_qp_2(H[0, 0], H[0, 1], H[1, 1], f[0], f[1], -1.0, 0.5, -0.5, 1.0)
            np.testing.assert_allclose(one, x, atol=1e-9)
    assert cases == {0, 1, 2}  # every case was exercised


def test_two_motor_closed_form_on_arrays_matches_floats():
    """box_qp_2 on stacked arrays (np.clip, np.where) equals its float form problem by problem."""
    rng = np.random.default_rng(3)
    J = rng.normal(size=(50, 4, 2))
    H = np.swapaxes(J, 1, 2) @ J
    f = 3.0 * rng.normal(size=(50, 2))
    lo, hi = -rng.uniform(0.1, 1, (50, 2)), rng.uniform(0.1, 1, (50, 2))
    x0, x1 = box_qp_2(
        H[:, 0, 0], H[:, 0, 1], H[:, 1, 1], f[:, 0], f[:, 1], lo[:, 0], hi[:, 0], lo[:, 1],
        hi[:, 1], clip=np.clip, pick=np.where,
    )  # fmt: skip
    for i in range(50):
        args = (H[i, 0, 0], H[i, 0, 1], H[i, 1, 1], *f[i], lo[i, 0], hi[i, 0], lo[i, 1], hi[i, 1])
        assert box_qp_2(*(float(a) for a in args)) == pytest.approx((x0[i], x1[i]), abs=1e-12)
        ref = solve_box_qp(H[i : i + 1], f[i : i + 1], lo[i : i + 1], hi[i : i + 1]).x[0]
        np.testing.assert_allclose((x0[i], x1[i]), ref, atol=1e-9)


def test_outside_workspace_gives_closest_reachable():
    """A goal no region reaches returns the exact closest reachable α with a positive objective."""
    pb = steps_scaled_regions(6)
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"])
    goal = np.full(9, 5.0)
    alpha, region, _, obj, _ = solve_one(prob, goal)
    x, ref, k, _ = bvls_regions(pb["J"], pb["c"], pb["lo"], pb["hi"], goal)
    assert obj > 1.0 and region == k and obj == pytest.approx(ref, rel=1e-12)
    np.testing.assert_allclose(alpha, x, atol=1e-6)


def test_zero_weights_ignore_coordinates():
    """Zero-weight coordinates are ignored, whatever the goal holds there (NaN included)."""
    pb = steps_scaled_regions(7)
    observed = np.zeros(9)
    observed[3:] = 1.0
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"], observed)
    goal = np.random.default_rng(0).normal(scale=0.05, size=9)
    a = solve(prob, np.where(observed > 0, goal, np.nan))
    ref = bvls_regions(pb["J"][:, 3:], pb["c"][:, 3:], pb["lo"], pb["hi"], goal[3:])
    np.testing.assert_allclose(a.alpha[0], ref[0], atol=1e-9)
    assert a.objective[0] == pytest.approx(ref[1], rel=1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_polytope_qp_matches_osqp_and_slsqp(seed):
    """The polytope QP kernel agrees with OSQP and with SLSQP (an independent reference)."""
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


def test_polytope_regions_branch_and_bound_is_exact():
    """Polytope regions solved by branch and bound equal OSQP over every region."""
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
    prob = build_problem(J, c, -np.ones((r, p)), np.ones((r, p)), polytope=(A, b, centres))
    for _ in range(5):
        goal = rng.normal(size=n)
        _, region, _, obj, ok = solve_one(prob, goal)
        every = solve_osqp(RegionIK(J, c, -np.ones((r, p)), np.ones((r, p)), A=A, b=b), goal)
        assert ok and region == every.region and obj == pytest.approx(every.objective, abs=1e-9)


def test_nan_goal_entries_are_ignored_like_osqp():
    """A goal with NaN entries is solved on the remaining coordinates, as OSQP and BVLS do."""
    pb = random_regions(4, r=3)
    goal = pb["goal"].copy()
    goal[:3] = np.nan
    w = np.where(np.isnan(goal), 0.0, 1.0)
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"], w)
    alpha, _, _, obj, _ = solve_one(prob, np.nan_to_num(goal))
    osqp = solve_osqp(RegionIK(pb["J"], pb["c"], pb["lo"], pb["hi"]), goal)
    x, ref, _, _ = bvls_regions(pb["J"][:, 3:], pb["c"][:, 3:], pb["lo"], pb["hi"], goal[3:])
    np.testing.assert_allclose(alpha, x, atol=1e-8)
    assert obj == pytest.approx(ref, rel=1e-9) and osqp.objective == pytest.approx(ref, rel=1e-6)


def test_kmeans_cell_bounding_boxes_match_linprog():
    """Each k-means cell's bounding box (exact LPs by the active-set kernel) equals scipy linprog's."""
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


def _kkt_gap(
    J: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray, goal: np.ndarray, x: np.ndarray
) -> float:
    """How far x is from a box least-squares optimum (0 when optimal): the projected gradient
    of ½‖J x + c − goal‖² times the box width (a motor within 1e-9 of it from a bound is on it)."""
    grad = J.T @ (J @ x + c - goal)
    near = 1e-9 * (hi - lo)
    proj = np.where(
        x <= lo + near, np.minimum(grad, 0.0), np.where(x >= hi - near, np.maximum(grad, 0.0), grad)
    )
    return float(np.max(np.abs(proj) * (hi - lo)))


@pytest.mark.parametrize("p", [6, 8])
def test_active_set_is_exact_on_nearly_redundant_motors(p):
    """Beyond P = 5 (the active-set path), regions of a finger with more motors than effects
    (κ(H) > 10⁶) give an optimum: no region's BVLS value is lower, and the KKT conditions hold
    at the answer (BVLS itself stops short on some of these goals), single goals and batches alike."""
    from pipeline.models.fit import FitConfig, fit_model
    from tests.problems import finger_data

    rng = np.random.default_rng(p)
    data = finger_data(p, rng)
    model = fit_model(data, FitConfig(order=1, partition="grid", grid_shape=(2,) + (1,) * (p - 1)))
    J, c = model.first_order_terms()
    lo, hi = model.partition.boxes[:, :, 0], model.partition.boxes[:, :, 1]
    assert np.linalg.cond(np.einsum("rnp,rnq->rpq", J, J)).min() > 1e6
    prob = build_problem(J, c, lo, hi)
    goals = model.predict(rng.uniform(-100.0, 1100.0, (40, p)))
    goals += rng.normal(scale=2e-3, size=goals.shape)
    batch = solve(prob, goals)
    for i, g in enumerate(goals):
        _, obj, _, _ = bvls_regions(J, c, lo, hi, g)
        x, r, _, single, _ = solve_one(prob, g)
        for value, a, k in ((single, x, r), (batch.objective[i], batch.alpha[i], batch.region[i])):
            assert value <= obj * (1 + 1e-9)
            assert _kkt_gap(J[k], c[k], lo[k], hi[k], g, a) <= 1e-9 * obj


def test_an_active_set_solve_stopped_at_its_limit_is_not_reported_converged(monkeypatch):
    """Beyond P = 5, a region whose active-set solve hit the iteration limit makes its goal's
    answer converged = False (the bundle's max_iter), single goals and batches alike."""
    import pipeline.runtime.kernels.boxqp as boxqp

    pb = random_regions(3, p=6, r=4, n=8)
    prob = build_problem(pb["J"], pb["c"], pb["lo"], pb["hi"])
    assert prob.kernel == "screen" and prob.data.maps is None
    far = pb["goal"] + 5.0 * (pb["goal"] - pb["c"][0])  # optimum on a face in every region
    goals = np.stack([far, pb["goal"]])
    assert solve(prob, goals).converged.all() and solve_one(prob, far)[4]
    limited = boxqp.solve_polytope_qp
    monkeypatch.setattr(
        boxqp, "solve_polytope_qp", lambda *a, **k: limited(*a, **{**k, "max_iter": 1})
    )
    assert not solve_one(prob, far)[4]
    assert not solve(prob, goals).converged[0]
