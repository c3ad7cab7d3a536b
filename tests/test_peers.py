"""Peers and spline-distilled local models: the spline, the GP, the study, the bundle, bad input."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from model_problems import LOWER, UPPER, data_for, grid_alpha, polynomial_shapes

from pipeline.errors import ConfigError
from pipeline.export import export_bundle
from pipeline.models import FitConfig, dense_grid, fit_model
from pipeline.models.spline import SMOOTHING, fit_spline
from pipeline.runtime import IKBundle
from pipeline.table import make_table, write_table
from pipeline.validate import StudyConfig, run_study, validate_file
from pipeline.validate.peers import fit_peer


def _smooth_shapes(alpha: np.ndarray) -> np.ndarray:
    """Shapes [m] that are a smooth non-polynomial function of α: two markers on arcs."""
    z = (alpha - (LOWER + UPPER) / 2) / ((UPPER - LOWER) / 2)
    a, b = z[:, 0], z[:, 1]
    cols = [np.sin(a + 0.5 * b), np.cos(b) * 0.5, a * b, np.sin(2 * b), a**2, np.cos(a - b)]
    return 0.01 * np.stack(cols, axis=1)


def _noisy(alpha: np.ndarray, sigma: float, seed: int = 0) -> np.ndarray:
    shapes = _smooth_shapes(alpha)
    return shapes + np.random.default_rng(seed).normal(scale=sigma, size=shapes.shape)


def test_spline_smoothing_by_inner_cv_filters_noise_and_interpolates_clean_data():
    """Noisy samples get λ > the smallest and a prediction closer to the truth than the noise; clean ones the smallest λ."""
    alpha = grid_alpha(15, 11)
    probe = np.random.default_rng(1).uniform(LOWER, UPPER, size=(200, 2))
    truth = _smooth_shapes(probe)
    noisy = fit_spline(alpha, _noisy(alpha, 2e-4), LOWER, UPPER, seed=0)
    rms = np.sqrt(np.mean((noisy.predict(probe) - truth) ** 2))
    assert rms < 0.7 * 2e-4 and noisy.smoothing[0] > SMOOTHING[0]
    clean = fit_spline(alpha, _smooth_shapes(alpha), LOWER, UPPER, seed=0)
    assert clean.smoothing[0] == SMOOTHING[0]
    assert np.abs(clean.predict(alpha) - _smooth_shapes(alpha)).max() < 1e-6


def test_spline_and_gp_fit_each_output_on_the_samples_that_observed_it():
    """A marker missing from some samples is fitted on the rest; the always-seen one as if fitted alone."""
    alpha = grid_alpha(11, 9)
    shapes = _smooth_shapes(alpha)
    gappy = shapes.copy()
    gappy[::3, 3:6] = np.nan
    probe = np.random.default_rng(2).uniform(LOWER, UPPER, size=(50, 2))
    for name in ("rbf", "gp"):
        alone = fit_peer(name, data_for(alpha, shapes[:, :3]), seed=0)(probe)
        part = fit_peer(name, data_for(alpha, gappy), seed=0)(probe)
        assert np.isfinite(part).all()
        assert np.abs(part[:, :3] - alone).max() < 1e-12
        assert np.abs(part[:, 3:] - _smooth_shapes(probe)[:, 3:]).max() < 5e-4  # 5 % of 0.01


def test_distilled_first_order_regions_are_planes_through_the_spline():
    """Fitted to the spline, first-order tree regions follow it more closely, and the truth better, than regions fitted to the samples."""
    alpha = grid_alpha(15, 11)
    data = data_for(alpha, _noisy(alpha, 2e-4))
    probe = np.random.default_rng(3).uniform(LOWER, UPPER, size=(300, 2))
    spline = fit_spline(data.alpha, data.shapes, LOWER, UPPER, seed=0).predict(probe)
    truth = _smooth_shapes(probe)
    errors, to_spline = {}, {}
    for target in ("samples", "spline"):
        model = fit_model(data, FitConfig(partition="tree", regions=24, target=target))
        assert model.order == 1 and model.partition.kind == "tree" and model.n_regions == 24
        errors[target] = np.sqrt(np.mean((model.predict(probe) - truth) ** 2))
        to_spline[target] = np.sqrt(np.mean((model.predict(probe) - spline) ** 2))
    assert to_spline["spline"] < 0.8 * to_spline["samples"]
    assert errors["spline"] < 0.9 * errors["samples"]


def test_dense_grid_keeps_the_sampling_aspect_and_spans_the_limits():
    """A 46 × 16 sweep gives a dense grid of about 4096 points with about the same aspect, corners on the limits."""
    a0, a1 = np.meshgrid(np.linspace(0, 450, 46), np.linspace(0, 1500, 16), indexing="ij")
    alpha = np.stack([a0.ravel(), a1.ravel()], axis=1)
    grid = dense_grid(alpha, np.array([0.0, 0.0]), np.array([450.0, 1500.0]))
    n0, n1 = (np.unique(grid[:, i]).shape[0] for i in range(2))
    assert abs(n0 * n1 - 4096) < 150 and abs(n0 / n1 - 46 / 16) < 0.1
    assert grid.min(axis=0).tolist() == [0.0, 0.0] and grid.max(axis=0).tolist() == [450.0, 1500.0]


def _study(**kw):
    return StudyConfig(folds=3, orders=(1,), partitions=("grid", "tree"), regions=(1, 4, 9), **kw)


@pytest.fixture(scope="module")
def smooth_table(tmp_path_factory):
    """A noisy smooth (non-polynomial) table on a 15 × 11 sweep."""
    alpha = grid_alpha(15, 11)
    path = tmp_path_factory.mktemp("smooth") / "t.parquet"
    write_table(path, make_table(alpha, _noisy(alpha, 1e-4), [0, 1]))
    return path


def test_peers_are_scored_on_the_same_folds_and_never_selected(smooth_table, tmp_path):
    """cv.csv holds rbf and gp rows (order empty, 1 region), report.md a peers section; the pick is a local model."""
    out, sel = tmp_path / "rep", tmp_path / "selected.json"
    result = validate_file(smooth_table, out, _study(), selected=sel, workers=1)
    with open(out / "cv.csv") as fh:
        rows = list(csv.DictReader(fh))
    peers = [r for r in rows if r["partition"] in ("rbf", "gp")]
    assert len(peers) == 6 and len(rows) == result.rows
    assert {(r["order"], r["regions"], r["target"], r["ik_alpha_error"]) for r in peers} == {
        ("", "1", "", "")
    }
    assert sorted(r["fold"] for r in peers if r["partition"] == "rbf") == ["0", "1", "2"]
    assert {r["target"] for r in rows if r["partition"] == "tree"} == {"samples", "spline"}
    report = (out / "report.md").read_text()
    section = report.split("## Peers")[1].split("\n## ")[0]
    assert "| peer rbf |" in section and "| peer gp |" in section
    assert "fitted to the spline" in section and "The selection is " in section
    doc = json.loads(sel.read_text())
    assert doc["partition"] in ("grid", "tree") and doc["order"] == 1
    assert doc["target"] == doc["fit"]["target"]


def test_empty_peer_list_turns_the_peers_off(smooth_table):
    """peers = () scores no peer; targets = ("samples",) fits nothing to the spline."""
    from pipeline.models import FitData
    from pipeline.table import read_table

    data = FitData.from_table(read_table(smooth_table))
    result = run_study(data, _study(peers=(), targets=("samples",)), workers=1)
    assert result.peers == [] and {r["target"] for r in result.rows} == {"samples"}


def test_spline_target_selection_exports_an_ordinary_first_order_bundle(smooth_table, tmp_path):
    """A selection fitted to the spline exports a first-order box bundle whose IK inverts its own predictions."""
    sel = tmp_path / "models" / "selected.json"
    validate_file(smooth_table, tmp_path / "rep", _study(targets=("spline",), peers=()),
                  selected=sel, workers=1)  # fmt: skip
    assert json.loads(sel.read_text())["target"] == "spline"
    bundle = tmp_path / "models" / "b.npz"
    export_bundle(sel, bundle)
    ik = IKBundle.load(bundle)
    alpha0 = np.random.default_rng(4).uniform(LOWER + 20, UPPER - 20, size=(5, 2))
    sol = ik.solve_batch(ik.predict(alpha0))
    assert ik.model.order == 1 and ik.model.partition.kind in ("grid", "tree")
    assert np.abs(np.asarray(sol.alpha) - alpha0).max() < 1e-3


def test_a_table_too_small_for_a_peer_or_the_spline_names_the_minimum(tmp_path):
    """Five samples in 3 folds are refused in one line naming the smallest table the spline needs."""
    alpha = grid_alpha(3, 2)[:5]
    data = data_for(alpha, polynomial_shapes(alpha, 1))
    with pytest.raises(
        ConfigError,
        match=r"the rbf peer needs 6 samples in every training fold, so a table of at least 9 samples for 3 folds; this one has 5",
    ):
        run_study(data, _study(), workers=1)  # fmt: skip
    with pytest.raises(ConfigError, match=r"spline-distilled local models need 6 samples"):
        run_study(data, _study(peers=()), workers=1)
    with pytest.raises(ConfigError, match=r"peers must list distinct peers of \['rbf', 'gp'\]"):
        _study(peers=("rbf", "mlp"))
