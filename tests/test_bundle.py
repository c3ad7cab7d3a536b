"""The IK bundle: export, load checks, predictions, solves and bad goals."""

from __future__ import annotations

import io
import json
import threading
import zipfile

import numpy as np
import pytest

from pipeline._io import canonical_json, sha256_file
from pipeline.errors import BadGoalError, BundleError
from pipeline.export import export_bundle
from pipeline.models.fit import FitConfig, FitData, fit_model
from pipeline.runtime import IKBundle, IKStatus
from pipeline.runtime._npz import MANIFEST_MEMBER
from tests.reference_ik import RegionIK, solve_osqp


def _finger_data(folder) -> FitData:
    alpha = np.loadtxt(folder / "alpha.csv", delimiter=",")
    shapes = np.loadtxt(folder / "shapes.csv", delimiter=",")
    return FitData(
        alpha, shapes, shapes[0], alpha.min(axis=0), alpha.max(axis=0), np.arange(3, dtype=np.int64)
    )


@pytest.fixture(scope="module")
def bundles(tmp_path_factory, finger_data):
    """Bundles of models fitted on the shared finger data: first-order tree and k-means, third-order grid."""
    root = tmp_path_factory.mktemp("bundles")
    data = _finger_data(finger_data)
    out = {}
    for name, cfg in {
        "tree": FitConfig(order=1, partition="tree", regions=40),
        "kmeans": FitConfig(order=1, partition="kmeans", regions=9),
        "cubic": FitConfig(order=3, partition="grid", regions=4, grid_shape=(2, 2)),
    }.items():
        model = fit_model(data, cfg)
        model.save(root / f"{name}.model.npz", {"fit": cfg.to_json(), "table_sha256": "0" * 64})
        export_bundle(root / f"{name}.model.npz", root / f"{name}.npz")
        out[name] = (root / f"{name}.npz", model)
    return out


def _rewrite(path, edit):
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    edit(members)
    with zipfile.ZipFile(path, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)


def test_bundle_predictions_equal_the_models(bundles):
    """A loaded bundle predicts what the fitted model predicts, to 1e-12, for (P,) and (B, P)."""
    for path, model in bundles.values():
        ik = IKBundle.load(path)
        a = np.random.default_rng(0).uniform(model.lower, model.upper, (50, 2))
        np.testing.assert_allclose(ik.predict(a), model.predict(a), rtol=0, atol=1e-12)
        np.testing.assert_allclose(ik.predict(a[0]), model.predict(a[0]), rtol=0, atol=1e-12)


def test_export_is_byte_identical_and_idempotent(bundles, tmp_path):
    """Exporting the same model twice gives the same bytes; a third export writes nothing."""
    path, _ = bundles["tree"]
    model_file = path.with_name("tree.model.npz")
    first = export_bundle(model_file, tmp_path / "a.npz")
    export_bundle(model_file, tmp_path / "b.npz")
    assert sha256_file(tmp_path / "a.npz") == sha256_file(tmp_path / "b.npz") == sha256_file(path)
    mtime = (tmp_path / "a.npz").stat().st_mtime_ns
    again = export_bundle(model_file, tmp_path / "a.npz")
    assert (
        not first.up_to_date
        and again.up_to_date
        and (tmp_path / "a.npz").stat().st_mtime_ns == mtime
    )


def test_bundle_manifest_records_provenance(bundles):
    """The manifest names markers, units, limits, partition, order, normalisation and sources."""
    m = IKBundle.load(bundles["tree"][0]).manifest
    assert m["marker_ids"] == [0, 1, 2] and m["units"]["alpha"] == "steps" and m["order"] == 1
    assert m["partition"] == "tree" and m["motor_limits"] == [[0.0, 450.0], [0.0, 1500.0]]
    assert m["normalisation"]["kind"] == "per_region"
    assert (
        m["provenance"]["table_sha256"] == "0" * 64 and len(m["provenance"]["model_sha256"]) == 64
    )
    assert all(len(v["sha256"]) == 64 for v in m["arrays"].values())


def test_tampered_bundle_is_refused(bundles, tmp_path):
    """A flipped byte in an array is refused with a checksum error."""
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bundles["tree"][0].read_bytes())

    def flip(members):
        data = bytearray(members["coef.npy"])
        data[-3] ^= 0x40
        members["coef.npy"] = bytes(data)

    _rewrite(bad, flip)
    with pytest.raises(BundleError, match="checksum mismatch"):
        IKBundle.load(bad)


def test_wrong_schema_version_is_refused(bundles, tmp_path):
    """A bundle of another schema version is refused, naming the version."""
    bad = tmp_path / "v99.npz"
    bad.write_bytes(bundles["tree"][0].read_bytes())

    def bump(members):
        m = json.loads(members[MANIFEST_MEMBER])
        m["schema_version"] = 99
        members[MANIFEST_MEMBER] = canonical_json(m).encode()

    _rewrite(bad, bump)
    with pytest.raises(BundleError, match="schema version 99"):
        IKBundle.load(bad)


def test_model_artifact_is_not_a_bundle(bundles):
    """Loading a model artifact as a bundle is refused, pointing to softik export."""
    with pytest.raises(BundleError, match="softik export"):
        IKBundle.load(bundles["tree"][0].with_name("tree.model.npz"))


def test_truncated_bundle_is_refused(bundles, tmp_path):
    """A bundle cut short is refused, not half-loaded."""
    data = bundles["tree"][0].read_bytes()
    bad = tmp_path / "cut.npz"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(BundleError):
        IKBundle.load(bad)


def test_pickled_array_is_refused(bundles, tmp_path):
    """An array that needs pickle (even with a matching checksum) is refused; nothing executes."""
    bad = tmp_path / "pickle.npz"
    bad.write_bytes(bundles["tree"][0].read_bytes())

    def inject(members):
        buf = io.BytesIO()
        np.save(buf, np.array([{"x": 1}], dtype=object), allow_pickle=True)
        members["coef.npy"] = buf.getvalue()
        m = json.loads(members[MANIFEST_MEMBER])
        m["arrays"]["coef"]["sha256"] = __import__("hashlib").sha256(buf.getvalue()).hexdigest()
        members[MANIFEST_MEMBER] = canonical_json(m).encode()

    _rewrite(bad, inject)
    with pytest.raises(BundleError, match="pickle"):
        IKBundle.load(bad)


def test_own_prediction_returns_original_alpha(bundles):
    """Solving the model's own prediction at α0 returns α0 with status optimal."""
    path, model = bundles["tree"]
    ik = IKBundle.load(path)
    boxes = model.partition.boxes
    rng = np.random.default_rng(1)
    for r in rng.choice(model.n_regions, 12, replace=False):
        lo, hi = boxes[r, :, 0], boxes[r, :, 1]
        a0 = lo + (hi - lo) * rng.uniform(0.2, 0.8, 2)
        res = ik.solve(model.predict(a0))
        assert res.status is IKStatus.OPTIMAL and res.objective < 1e-20
        np.testing.assert_allclose(res.alpha, a0, atol=1e-6)


def test_solution_is_exact_and_consistent_with_predict(bundles):
    """Bundle solves equal OSQP over every region, and predict at α in its region gives the objective."""
    path, model = bundles["tree"]
    ik = IKBundle.load(path)
    J, c = model.first_order_terms()
    boxes = model.partition.boxes
    problem = RegionIK(J, c, boxes[..., 0], boxes[..., 1])
    rng = np.random.default_rng(2)
    for _ in range(4):
        goal = model.predict(rng.uniform(model.lower, model.upper)) + rng.normal(scale=0.01, size=9)
        res = ik.solve(goal)
        ref = solve_osqp(problem, goal)
        assert res.objective == pytest.approx(ref.objective, rel=1e-6, abs=1e-12)
        e = model.predict(res.alpha, region=res.region) - goal
        assert 0.5 * e @ e == pytest.approx(res.objective, rel=1e-9, abs=1e-15)


def test_kmeans_bundle_is_exact_over_cells(bundles):
    """A k-means bundle's solves equal OSQP over every Voronoi cell inside the motor box."""
    path, model = bundles["kmeans"]
    ik = IKBundle.load(path)
    part = model.partition
    J, c = model.first_order_terms()
    eye = np.eye(2)
    A = np.concatenate([part.cell_A, np.broadcast_to(np.vstack([eye, -eye]), (9, 4, 2))], axis=1)
    b = np.concatenate(
        [part.cell_b, np.broadcast_to(np.concatenate([part.upper, -part.lower]), (9, 4))], axis=1
    )
    problem = RegionIK(
        J, c, np.broadcast_to(part.lower, (9, 2)), np.broadcast_to(part.upper, (9, 2)), A=A, b=b
    )
    rng = np.random.default_rng(3)
    for _ in range(4):
        goal = model.predict(rng.uniform(model.lower, model.upper)) + rng.normal(
            scale=0.005, size=9
        )
        res = ik.solve(goal)
        ref = solve_osqp(problem, goal)
        assert res.objective == pytest.approx(ref.objective, rel=1e-6, abs=1e-12)
        assert np.all(A[res.region] @ res.alpha <= b[res.region] + 1e-9)  # α lies in its cell


def test_higher_order_bundle_recovers_alpha(bundles):
    """A third-order bundle returns α0 for its own prediction, with every region policy."""
    path, model = bundles["cubic"]
    rng = np.random.default_rng(4)
    alphas = rng.uniform(model.lower + 40, model.upper - 40, (5, 2))
    for policy in ("tree", "first_order", "best"):
        ik = IKBundle.load(path, policy=policy)
        for a0 in alphas:
            res = ik.solve(model.predict(a0))
            assert res.objective < 1e-14, policy
            np.testing.assert_allclose(ik.predict(res.alpha), model.predict(a0), atol=1e-6)


def test_partial_goal_under_tree_policy_refines_the_best_regions(bundles):
    """A tip-only goal is not routed by the whole-shape selector: "tree" answers it as "best"."""
    path, model = bundles["cubic"]
    tree, best = IKBundle.load(path, policy="tree"), IKBundle.load(path, policy="best")
    rng = np.random.default_rng(11)
    for a0 in rng.uniform(model.lower + 40, model.upper - 40, (6, 2)):
        tip = model.predict(a0)[-3:]
        a, b = tree.solve_tip(tip), best.solve_tip(tip)
        assert a.region == b.region and a.objective == pytest.approx(b.objective, abs=1e-15)
        np.testing.assert_allclose(a.alpha, b.alpha)


@pytest.mark.parametrize(
    "goal, match",
    [
        (np.zeros(8), "9 entries"),
        (np.full(9, np.nan), "no finite entry"),
        (np.array([0.0] * 8 + [np.inf]), "infinite"),
        ("not numbers", "9 numbers"),
    ],
)
def test_bad_goals_raise_bad_goal_error(bundles, goal, match):
    """Wrong length, all NaN, infinite or non-numeric goals each raise BadGoalError."""
    ik = IKBundle.load(bundles["tree"][0])
    with pytest.raises(BadGoalError, match=match):
        ik.solve(goal)


def test_bad_partial_goals_and_weights_are_refused(bundles):
    """Unknown markers, negative weights and a bad row in a batch each raise BadGoalError."""
    ik = IKBundle.load(bundles["tree"][0])
    with pytest.raises(BadGoalError, match="not in the model"):
        ik.solve([[0.0, 0.0, 0.5]], markers=[7])
    with pytest.raises(BadGoalError, match="non-negative"):
        ik.solve(np.zeros(9), weights=-np.ones(9))
    goals = np.zeros((3, 9))
    goals[1] = np.nan
    with pytest.raises(BadGoalError, match="goal 1"):
        ik.solve_batch(goals)


def test_unreachable_goal_returns_closest_with_status(bundles):
    """A goal outside the workspace returns the closest reachable α, inside the limits, flagged."""
    path, model = bundles["tree"]
    ik = IKBundle.load(path)
    res = ik.solve_tip([0.5, 0.5, 0.0])
    assert res.status is IKStatus.OUTSIDE_WORKSPACE and not res.ok
    assert np.all(res.alpha >= model.lower) and np.all(res.alpha <= model.upper)
    assert np.isnan(res.residual_mm[:2]).all() and res.residual_mm[2] > 100


def test_rounding_reevaluates_at_whole_steps(bundles):
    """Rounded solves return whole steps and the model's objective there."""
    path, model = bundles["tree"]
    ik = IKBundle.load(path)
    goal = model.predict(np.array([123.4, 567.8]))
    res = ik.solve(goal, round_steps=True)
    assert res.rounded and np.all(res.alpha == np.rint(res.alpha))
    e = model.predict(res.alpha) - goal
    assert res.objective == pytest.approx(0.5 * e @ e, rel=1e-12)


def test_batch_matches_single_solves_with_mixed_masks(bundles):
    """solve_batch equals solve goal by goal, including goals that leave markers out."""
    path, model = bundles["tree"]
    ik = IKBundle.load(path)
    rng = np.random.default_rng(5)
    goals = model.predict(rng.uniform(model.lower, model.upper, (30, 2))) + rng.normal(
        scale=0.003, size=(30, 9)
    )
    goals[::3, :6] = np.nan
    batch = ik.solve_batch(goals)
    for i in range(30):
        one = ik.solve(goals[i])
        assert one.region == batch.region[i] and one.objective == pytest.approx(
            batch.objective[i], rel=1e-9, abs=1e-18
        )
        np.testing.assert_allclose(one.alpha, batch.alpha[i], atol=1e-6)
        assert one.status.value == batch.status[i]


def test_batch_of_complete_goals_matches_single_solves(bundles):
    """A batch with every coordinate given (the unweighted fast path) equals solve goal by goal."""
    path, model = bundles["tree"]
    ik = IKBundle.load(path)
    rng = np.random.default_rng(6)
    goals = model.predict(rng.uniform(model.lower, model.upper, (40, 2)))
    goals[::2] += rng.normal(scale=0.003, size=(20, 9))  # half reachable, half not
    batch = ik.solve_batch(goals)
    for i in range(40):
        one = ik.solve(goals[i])
        assert one.region == batch.region[i] and one.status.value == batch.status[i]
        np.testing.assert_allclose(one.alpha, batch.alpha[i], atol=1e-6)
        np.testing.assert_allclose(one.residual_mm, batch.residual_mm[i], rtol=1e-9, atol=1e-12)
    assert set(batch.status) == {"optimal", "outside_workspace"}


def test_concurrent_solves_agree_and_arrays_are_read_only(bundles):
    """Threads sharing one bundle get the serial answers; its arrays and results are read-only."""
    path, model = bundles["tree"]
    ik = IKBundle.load(path)
    rng = np.random.default_rng(6)
    goals = model.predict(rng.uniform(model.lower, model.upper, (40, 2)))
    goals[1::2, :3] = np.nan  # exercise the per-mask cache from many threads
    serial = [ik.solve(g).alpha for g in goals]
    out: dict[int, np.ndarray] = {}

    def work(k):
        for i in range(k, 40, 4):
            out[i] = ik.solve(goals[i]).alpha

    fresh = IKBundle.load(path)
    ik = fresh
    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(40):
        np.testing.assert_allclose(out[i], serial[i], atol=1e-9)
    assert not ik.model.coef.flags.writeable and not ik.solve(goals[0]).alpha.flags.writeable


@pytest.mark.parametrize("name", ["kmeans", "cubic"])
def test_batch_matches_single_solves_for_polytope_and_higher_order(bundles, name):
    """solve_batch on k-means and higher-order bundles equals solve goal by goal."""
    path, model = bundles[name]
    ik = IKBundle.load(path)
    rng = np.random.default_rng(7)
    goals = model.predict(rng.uniform(model.lower, model.upper, (6, 2))) + rng.normal(
        scale=0.002, size=(6, 9)
    )
    goals[0, :3] = np.nan
    batch = ik.solve_batch(goals)
    for i in range(6):
        one = ik.solve(goals[i])
        assert one.region == batch.region[i] and one.objective == pytest.approx(
            batch.objective[i], rel=1e-9, abs=1e-18
        )


@pytest.mark.parametrize("policy", ["tree", "best", "first_order"])
def test_higher_order_batch_of_partial_goals_matches_single_solves(bundles, policy):
    """solve_batch on a higher-order bundle, with tip-only, mixed-mask and whole goals, answers
    as solve goal by goal under every region policy (the refinement vectorised over goals)."""
    path, model = bundles["cubic"]
    ik = IKBundle.load(path, policy=policy)
    rng = np.random.default_rng(8)
    goals = model.predict(rng.uniform(model.lower, model.upper, (24, 2))) + rng.normal(
        scale=0.002, size=(24, 9)
    )
    goals[::3, :6] = np.nan  # tip only
    goals[1::3, 3:6] = np.nan  # the middle marker left out
    goals[5] += 0.05  # one goal far out of reach
    batch = ik.solve_batch(goals)
    for i in range(24):
        one = ik.solve(goals[i])
        assert one.region == batch.region[i], i
        assert one.objective == pytest.approx(batch.objective[i], rel=1e-9, abs=1e-18), i
        np.testing.assert_allclose(one.alpha, batch.alpha[i], atol=1e-6)
        assert one.status.value == batch.status[i]


@pytest.mark.parametrize("order, share", [(2, 1.0), (3, 1.0), (5, 0.97)])
def test_higher_order_matches_least_squares_in_the_same_region(tmp_path, finger_data, order, share):
    """Tree-selected higher-order solves reach scipy least_squares (trf, box) from the region's
    centre to 1e-6 or better (order 5, non-convex: for 97 % of goals; the rest converge to
    another local minimum), single and batched alike."""
    from scipy.optimize import least_squares

    model = fit_model(
        _finger_data(finger_data), FitConfig(order=order, partition="tree", regions=9)
    )
    model.save(tmp_path / "m.model.npz", {"fit": {}, "table_sha256": "0" * 64})
    export_bundle(tmp_path / "m.model.npz", tmp_path / "m.npz")
    ik = IKBundle.load(tmp_path / "m.npz", policy="tree")
    rng = np.random.default_rng(order)
    goals = model.predict(rng.uniform(model.lower, model.upper, (150, 2)))
    goals += rng.normal(scale=1e-3, size=goals.shape)
    batch = ik.solve_batch(goals)
    boxes = model.partition.boxes
    within = 0
    for b, g in enumerate(goals):
        res = ik.solve(g)
        assert res.status is not IKStatus.MAX_ITER
        r = res.region
        assert r == model.select_region(g) and batch.region[b] == r
        lo, hi = boxes[r, :, 0], boxes[r, :, 1]
        ref = least_squares(
            lambda a, r=r, g=g: model.predict(a, region=r) - g,
            0.5 * (lo + hi),
            jac=lambda a, r=r: model.jacobian(a, region=r),
            bounds=(lo, hi),
            method="trf",
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
        )
        within += res.objective <= ref.cost * (1 + 1e-6) + 1e-20
        assert batch.objective[b] == pytest.approx(res.objective, rel=1e-9, abs=1e-20)
        e = model.predict(res.alpha, region=r) - g
        assert 0.5 * e @ e == pytest.approx(res.objective, rel=1e-9)
        assert np.all(res.alpha >= lo) and np.all(res.alpha <= hi)
    assert within >= share * len(goals)
