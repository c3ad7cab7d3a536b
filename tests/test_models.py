"""Local polynomial models: exact recovery, partitions, Jacobians, artifacts, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from model_problems import LOWER, UPPER, data_for, grid_alpha, polynomial_shapes

from pipeline.errors import BundleError, FitError
from pipeline.models import FitConfig, FitData, fit_model, grid_partition, kmeans_partition
from pipeline.runtime.model import LocalPolyModel
from pipeline.table import make_table

CONFIGS = [("grid", 4, None), ("grid", 6, (3, 2)), ("kmeans", 3, None), ("tree", 4, None)]


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
@pytest.mark.parametrize(("partition", "regions", "shape"), CONFIGS)
def test_order_k_data_is_recovered_by_an_order_k_model(order, partition, regions, shape):
    """A degree-k polynomial is reproduced to 1e-9 m everywhere by an order-k model."""
    alpha = grid_alpha()
    shapes = polynomial_shapes(alpha, order)
    cfg = FitConfig(order=order, partition=partition, regions=regions, grid_shape=shape)
    model = fit_model(data_for(alpha, shapes), cfg)
    probe = np.random.default_rng(1).uniform(LOWER, UPPER, size=(200, 2))
    assert model.n_regions == (regions if shape is None else 6)
    assert np.abs(model.predict(probe) - polynomial_shapes(probe, order)).max() < 1e-9


def test_first_order_model_is_exact_on_piecewise_linear_data():
    """Data linear within each grid cell is fitted exactly in every cell, J and c included."""
    rng = np.random.default_rng(2)
    alpha = grid_alpha(25, 25)
    part = grid_partition(LOWER, UPPER, (3, 2))
    true_j = rng.normal(scale=1e-4, size=(6, 6, 2))  # (R, N, P) [m/step]
    true_c = rng.normal(scale=0.05, size=(6, 6))
    # keep samples away from the cell edges, where the true model is discontinuous
    r = part.region_of(alpha)
    inside = np.all((alpha > part.boxes[r, :, 0] + 1) & (alpha < part.boxes[r, :, 1] - 1), axis=1)
    alpha, r = alpha[inside], r[inside]
    shapes = np.einsum("bnp,bp->bn", true_j[r], alpha) + true_c[r]
    model = fit_model(
        data_for(alpha, shapes), FitConfig(order=1, partition="grid", grid_shape=(3, 2), regions=6)
    )
    jac, c = model.first_order_terms()
    assert np.allclose(jac, true_j, rtol=0, atol=1e-12) and np.allclose(
        c, true_c, rtol=0, atol=1e-9
    )
    assert np.abs(model.predict(alpha) - shapes).max() < 1e-10


def test_missing_outputs_are_fitted_on_the_samples_that_saw_them():
    """NaN entries do not disturb the fit: linear data with holes is still recovered exactly."""
    alpha = grid_alpha()
    shapes = polynomial_shapes(alpha, 1)
    holes = shapes.copy()
    holes[5:60, 0:3] = np.nan
    holes[100:140, 3:6] = np.nan
    model = fit_model(data_for(alpha, holes), FitConfig(order=1, partition="kmeans", regions=4))
    assert np.abs(model.predict(alpha) - shapes).max() < 1e-10


def _partitions():
    alpha = grid_alpha()
    shapes = polynomial_shapes(alpha, 3)
    data = data_for(alpha, shapes)
    tree = fit_model(data, FitConfig(order=1, partition="tree", regions=9)).partition
    return {
        "grid": grid_partition(LOWER, UPPER, (5, 3)),
        "kmeans": kmeans_partition(alpha, LOWER, UPPER, 11, seed=0),
        "tree": tree,
    }


PARTS = _partitions()
EDGES = np.concatenate([np.linspace(0, 400, 9), np.linspace(0, 1000, 9)])


def _brute_force(part, a):
    """Regions whose box holds ``a`` (half-open: lo < a <= hi, closed at the lower limit)."""
    lo, hi = part.boxes[:, :, 0], part.boxes[:, :, 1]
    above = (a > lo) | ((a == lo) & (lo == part.lower))
    return np.flatnonzero(np.all(above & (a <= hi), axis=1))


@settings(max_examples=150, deadline=None)
@given(
    st.floats(0, 1, allow_nan=False),
    st.floats(0, 1, allow_nan=False),
    st.booleans(),
)
def test_box_partitions_are_disjoint_and_covering(u0, u1, snap):
    """Every point of the box lies in exactly one grid/tree region, the one lookup names."""
    a = LOWER + np.array([u0, u1]) * (UPPER - LOWER)
    if snap:  # land on inner edges and thresholds too
        a = np.array([400 * round(u0 * 8) / 8, 1000 * round(u1 * 8) / 8])
    for name in ("grid", "tree"):
        part = PARTS[name]
        if snap and name == "tree":
            a = np.array([part.tree_threshold[0] if part.tree_feature[0] == 0 else a[0], a[1]])
        hits = _brute_force(part, a)
        assert hits.tolist() == [int(part.region_of(a[None])[0])], name


@settings(max_examples=150, deadline=None)
@given(st.floats(0, 1, allow_nan=False), st.floats(0, 1, allow_nan=False))
def test_kmeans_lookup_is_the_nearest_centre_and_inside_its_cell(u0, u1):
    """k-means lookup agrees with brute-force nearest centre; the point satisfies its cell's inequalities."""
    part = PARTS["kmeans"]
    a = LOWER + np.array([u0, u1]) * (UPPER - LOWER)
    z = (a - (LOWER + UPPER) / 2) / ((UPPER - LOWER) / 2)
    brute = int(np.argmin([np.sum((z - c) ** 2) for c in part.centres]))
    r = int(part.region_of(a[None])[0])
    assert r == brute
    rows = part.cell_rows[r]
    assert np.all(part.cell_A[r, :rows] @ a <= part.cell_b[r, :rows] + 1e-9)
    others = [q for q in range(part.n_regions) if q != r]
    strictly_inside_other = [
        np.all(part.cell_A[q, : part.cell_rows[q]] @ a < part.cell_b[q, : part.cell_rows[q]] - 1e-9)
        for q in others
    ]
    assert not any(strictly_inside_other)


def test_jacobian_matches_finite_differences():
    """The analytic Jacobian of an order-3 model agrees with central differences."""
    alpha = grid_alpha()
    model = fit_model(
        data_for(alpha, polynomial_shapes(alpha, 3)),
        FitConfig(order=3, partition="kmeans", regions=3),
    )
    rng = np.random.default_rng(3)
    for a in rng.uniform(LOWER + 10, UPPER - 10, size=(10, 2)):
        r = model.region_of(a)
        fd = np.stack(
            [(model.predict(a + h, r) - model.predict(a - h, r)) / 2e-3 for h in np.eye(2) * 1e-3],
            axis=1,
        )
        assert np.allclose(model.jacobian(a), fd, rtol=1e-6, atol=1e-12)
    assert model.jacobian(rng.uniform(LOWER, UPPER, size=(4, 2))).shape == (4, 6, 2)


def test_first_order_terms_reproduce_predict():
    """s = J_r α + c_r for α in region r, with J and c in steps."""
    alpha = grid_alpha()
    model = fit_model(
        data_for(alpha, polynomial_shapes(alpha, 2)),
        FitConfig(order=1, partition="tree", regions=6),
    )
    jac, c = model.first_order_terms()
    probe = np.random.default_rng(4).uniform(LOWER, UPPER, size=(50, 2))
    r = model.region_of(probe)
    assert np.allclose(
        np.einsum("bnp,bp->bn", jac[r], probe) + c[r], model.predict(probe), atol=1e-12
    )


def test_selector_names_the_region_of_training_shapes():
    """The shape → region tree sends every training shape to its own region."""
    alpha = grid_alpha()
    shapes = polynomial_shapes(alpha, 2)
    model = fit_model(
        data_for(alpha, shapes), FitConfig(order=2, partition="grid", regions=4, grid_shape=(2, 2))
    )
    assert np.array_equal(model.select_region(shapes), model.region_of(alpha))
    assert model.select_region(shapes[7]) == model.region_of(alpha[7])
    goal = shapes[7].copy()
    goal[:3] = np.nan
    assert 0 <= model.select_region(goal) < 4


def test_artifact_round_trips_with_identical_bytes(tmp_path):
    """Save, load and save again: same bytes, same predictions; tampering is refused."""
    alpha = grid_alpha()
    model = fit_model(
        data_for(alpha, polynomial_shapes(alpha, 2)),
        FitConfig(order=2, partition="kmeans", regions=5),
    )
    model.save(tmp_path / "a.npz", {"note": "x"})
    loaded, manifest = LocalPolyModel.load(tmp_path / "a.npz")
    loaded.save(tmp_path / "b.npz", {"note": "x"})
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert manifest["partition"] == "kmeans" and manifest["order"] == 2 and manifest["note"] == "x"
    probe = np.random.default_rng(5).uniform(LOWER, UPPER, size=(30, 2))
    assert np.array_equal(loaded.predict(probe), model.predict(probe))
    data = bytearray((tmp_path / "a.npz").read_bytes())
    data[len(data) // 3] ^= 0xFF
    (tmp_path / "c.npz").write_bytes(bytes(data))
    with pytest.raises(BundleError):
        LocalPolyModel.load(tmp_path / "c.npz")


def test_bad_inputs_get_fit_errors():
    """Empty data, an all-NaN marker, a starved or degenerate region and an unknown partition are refused."""
    alpha = grid_alpha()
    shapes = polynomial_shapes(alpha, 1)
    with pytest.raises(FitError, match="no samples"):
        FitData.from_table(make_table(np.zeros((0, 2)), np.zeros((0, 6)), [0, 1]))
    blind = shapes.copy()
    blind[:, 3:6] = np.nan
    with pytest.raises(FitError, match=r"marker\(s\) \[1\] are never observed"):
        FitData(alpha, blind, shapes[0], LOWER, UPPER, np.array([0, 1]))
    with pytest.raises(FitError, match="needs at least 21"):
        fit_model(
            data_for(alpha, shapes),
            FitConfig(order=5, partition="grid", grid_shape=(10, 8), regions=80),
        )
    with pytest.raises(FitError, match="determine only 3 of the 6 coefficients"):
        one_line = np.stack([alpha[:, 0], np.full(alpha.shape[0], 500.0)], axis=1)
        fit_model(data_for(one_line, shapes), FitConfig(order=2, partition="grid", regions=1))
    with pytest.raises(FitError, match="unknown partition 'voronoi'"):
        FitConfig(partition="voronoi")


def test_neighbour_borrowing_rescues_starved_regions():
    """With borrowing on, regions with too few samples of their own still fit, and fit well."""
    alpha = grid_alpha()
    shapes = polynomial_shapes(alpha, 2)
    data = data_for(alpha, shapes)
    for borrow in ("nearest", "margin"):
        cfg = FitConfig(
            order=2, partition="grid", grid_shape=(10, 8), regions=80, borrow=borrow, margin=0.2
        )
        model = fit_model(data, cfg)
        assert np.abs(model.predict(alpha) - shapes).max() < 1e-9


def test_batched_press_equals_the_scalar_press_of_each_subset():
    """press_many over C row subsets gives press of each subset (NaN rows and tiny subsets included)."""
    from pipeline.models.regression import press, press_many

    rng = np.random.default_rng(5)
    x = rng.normal(size=(4, 40, 3))
    u = rng.normal(size=(40, 6))
    u[3, 2] = np.nan
    rows = rng.random((4, 40)) < 0.5
    rows[3] = False
    rows[3, :3] = True  # 3 samples for 3 coefficients: inf
    got = press_many(x, u, rows, ridge=0.1)
    want = [press(x[c][rows[c]], u[rows[c]], ridge=0.1) for c in range(4)]
    assert np.isinf(got[3]) and np.isinf(want[3])
    assert np.allclose(got[:3], want[:3], rtol=1e-10)
