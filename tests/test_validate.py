"""validate: IK round trips, deterministic cross-validation, the finger-data claim, outputs, bad input."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from model_problems import LOWER, UPPER, data_for, grid_alpha, polynomial_shapes

from pipeline.errors import ConfigError, FitError
from pipeline.import_csv import import_csv
from pipeline.models import FitConfig, FitData, fit_model
from pipeline.table import make_table, read_table, write_table
from pipeline.validate import (
    CV_COLUMNS,
    Selection,
    StudyConfig,
    run_study,
    summarise,
    validate_file,
)
from pipeline.validate.ik import solve_goals

TIMING = ("fit_s", "ik_query_s")


@pytest.mark.parametrize(
    ("partition", "order"), [("tree", 1), ("grid", 1), ("kmeans", 1), ("grid", 2)]
)
def test_goal_from_the_models_own_prediction_returns_alpha0(partition, order):
    """IK of predict(α0) recovers α0 (well-conditioned, strictly inside a region)."""
    alpha = grid_alpha()
    data = data_for(alpha, polynomial_shapes(alpha, 2, markers=3))
    model = fit_model(data, FitConfig(order=order, partition=partition, regions=4))
    alpha0 = np.random.default_rng(7).uniform(
        LOWER + 0.1 * (UPPER - LOWER), UPPER - 0.1 * (UPPER - LOWER), size=(5, 2)
    )
    got, residual_mm, _ = solve_goals(model, model.predict(alpha0))
    assert np.abs(got - alpha0).max() < 1e-4
    assert np.nanmax(residual_mm) < 1e-6


def _small_study(**kw):
    """Local models fitted to the samples only, unless ``kw`` adds targets and peers."""
    return StudyConfig(
        **{
            "folds": 3,
            "orders": (1, 2),
            "partitions": ("grid", "kmeans", "tree"),
            "regions": (1, 4),
            "ik_samples_iterative": 3,
            "targets": ("samples",),
            "peers": (),
            **kw,
        }
    )


def test_cross_validation_is_deterministic_for_a_seed():
    """The same seed gives the same scores (peers and spline-fitted regions too), inline or on two workers; another seed differs."""
    alpha = grid_alpha(15, 11)
    shapes = polynomial_shapes(alpha, 3) + np.random.default_rng(0).normal(
        scale=1e-4, size=(165, 6)
    )
    data = data_for(alpha, shapes)

    def scores(result):
        rows = result.rows + result.peers
        return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]

    every = {"targets": ("samples", "spline"), "peers": ("rbf", "gp")}
    a = run_study(data, _small_study(**every), workers=1)
    b = run_study(data, _small_study(**every), workers=2)
    c = run_study(data, _small_study(seed=1, **every), workers=1)
    assert scores(a) == scores(b) and len(a.rows) == 3 * 3 * 2 * 2 + 3 * 2 * 2
    assert len(a.peers) == 3 * 2
    assert scores(a) != scores(c)


@pytest.fixture(scope="module")
def finger_table(finger_data, tmp_path_factory):
    """The shared real finger data as a shape table."""
    out = tmp_path_factory.mktemp("finger") / "finger.parquet"
    import_csv(finger_data / "alpha.csv", finger_data / "shapes.csv", out)
    return out


def test_local_first_order_models_halve_the_ik_error_on_finger_data(finger_table):
    """5-fold CV on the real finger: first-order local models beat one global linear model ≥ 2× in IK control error."""
    data = FitData.from_table(read_table(finger_table))
    config = StudyConfig(folds=5, orders=(1,), partitions=("tree", "grid"), regions=(1, 46))
    result = run_study(data, config, workers=1)
    mean = {}
    for row in result.rows:
        mean.setdefault((row["partition"], row["regions"] > 1), []).append(row["ik_alpha_error"])
    global_err = np.mean(mean[("tree", False)])
    for partition in ("tree", "grid"):
        assert np.mean(mean[(partition, True)]) * 2 <= global_err, partition


def test_validate_writes_every_output_and_is_then_up_to_date(tmp_path):
    """cv.csv has exactly the issue's columns; fig5.png, report.md and selected.json exist; a rerun does nothing."""
    alpha = grid_alpha(15, 11)
    shapes = polynomial_shapes(alpha, 2) + np.random.default_rng(1).normal(
        scale=1e-4, size=(165, 6)
    )
    table = tmp_path / "t.parquet"
    write_table(table, make_table(alpha, shapes, [0, 1]))
    out, sel = tmp_path / "rep", tmp_path / "models" / "selected.json"
    result = validate_file(table, out, _small_study(), selected=sel, workers=1)
    assert not result.up_to_date
    with open(out / "cv.csv") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CV_COLUMNS and len(rows) == 1 + result.rows
    assert (out / "fig5.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (out / "report.md").read_text()
    assert "## Selected" in report and "fig5.png" in report
    doc = json.loads(sel.read_text())
    assert doc["partition"] in ("grid", "kmeans", "tree") and doc["order"] in (1, 2)
    assert (
        len(doc["table_sha256"]) == 64
        and FitConfig(**{**doc["fit"], "grid_shape": None}).order == doc["order"]
    )
    again = validate_file(table, out, _small_study(), selected=sel, workers=1)
    assert again.up_to_date


def test_selection_is_byte_identical_across_runs(tmp_path):
    """Two runs of the same study write the same selected.json bytes: no timings leak into it."""
    alpha = grid_alpha(15, 11)
    shapes = polynomial_shapes(alpha, 2) + np.random.default_rng(2).normal(
        scale=1e-4, size=(165, 6)
    )
    table = tmp_path / "t.parquet"
    write_table(table, make_table(alpha, shapes, [0, 1]))
    docs = []
    for run in ("a", "b"):
        sel = tmp_path / run / "selected.json"
        validate_file(table, tmp_path / run / "rep", _small_study(), selected=sel, workers=1)
        docs.append(sel.read_text().replace(str(tmp_path / run), "RUN"))
    assert docs[0] == docs[1]
    assert "fit_s" not in json.loads(docs[0])["cv"]["mean"]


@pytest.fixture(scope="module")
def quadratic_table(tmp_path_factory):
    """A noisy second-order table: order 2 beats order 1 in forward error on it."""
    alpha = grid_alpha(15, 11)
    shapes = polynomial_shapes(alpha, 2) + np.random.default_rng(3).normal(
        scale=1e-5, size=(165, 6)
    )
    path = tmp_path_factory.mktemp("quadratic") / "t.parquet"
    write_table(path, make_table(alpha, shapes, [0, 1]))
    return path


def test_selection_is_first_order_by_default_and_any_order_when_empty(quadratic_table):
    """The default picks the best first-order configuration; select_orders = [] picks order 2 here."""
    result = run_study(FitData.from_table(read_table(quadratic_table)), _small_study(), workers=1)
    default = summarise(result.rows, 3)
    first = [c for c in default.configs if c["order"] == 1 and c["folds"] == 3]
    assert default.best["order"] == 1 and default.select_orders == (1,)
    assert default.best == min(first, key=lambda c: c["mean"]["forward_mean_mm"])
    assert default.best_any_order["order"] == 2
    anyorder = summarise(result.rows, 3, Selection(orders=()))
    assert anyorder.best is anyorder.best_any_order and anyorder.select_orders == (1, 2)
    assert anyorder.best["mean"]["forward_mean_mm"] < default.best["mean"]["forward_mean_mm"]
    only2 = summarise(result.rows, 3, Selection(orders=(2,)))
    assert only2.best == anyorder.best


def test_report_and_selection_state_the_best_configuration_over_every_order(
    quadratic_table, tmp_path
):
    """report.md sets the best configuration over every order (forward error, IK query) beside the selection; selected.json names it."""
    out, sel = tmp_path / "rep", tmp_path / "selected.json"
    result = validate_file(quadratic_table, out, _small_study(), selected=sel, workers=1)
    doc = json.loads(sel.read_text())
    top = result.summary.best_any_order
    assert doc["order"] == 1 and doc["select_orders"] == [1]
    assert doc["best_any_order"]["order"] == 2 == top["order"]
    assert doc["best_any_order"]["cv_mean"]["forward_mean_mm"] == top["mean"]["forward_mean_mm"]
    assert "ik_query_s" not in doc["best_any_order"]["cv_mean"]
    section = (out / "report.md").read_text().split("## Selected")[1].split("\n## ")[0]
    assert "among configurations of order 1" in section
    row = next(line for line in section.splitlines() if line.startswith("| best over every order"))
    assert f"order 2, {top['regions']} region" in row
    assert f"| {top['mean']['forward_mean_mm']:.3f} |" in row
    assert row.endswith(f"| {top['mean']['ik_query_s'] * 1e6:.1f} |")
    assert "select_orders = []" in section
    kmeans = (out / "report.md").read_text().split("The best k-means configuration")[1]
    assert kmeans.startswith(" (the original work's partition) of order 1 is kmeans, order 1,")


def test_select_orders_outside_the_study_is_refused_before_it_runs(
    quadratic_table, tmp_path, capsys
):
    """An order the study does not compare, a repeated order or a non-list is a one-line ConfigError."""
    with pytest.raises(
        ConfigError,
        match=r"select_orders \[3\] names order\(s\) \[3\] the study does not compare \(orders \[1, 2\]\)",
    ):
        validate_file(quadratic_table, tmp_path / "r", _small_study(), selected=tmp_path / "s.json",
                      selection=Selection(orders=(3,)), workers=1)  # fmt: skip
    assert not (tmp_path / "r").exists() and not (tmp_path / "s.json").exists()
    for bad in ((1, 1), "1", 1, (1.0,)):
        with pytest.raises(ConfigError, match="select_orders must"):
            Selection(orders=bad)
    from pipeline.cli import run

    argv = [
        "validate",
        str(quadratic_table),
        "--out",
        str(tmp_path / "r"),
        "--orders",
        "2,3",
        "--quiet",
    ]
    assert run(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "select_orders [1]" in err[0] and "--select-orders any" in err[0]


def test_bad_inputs_get_clear_errors(tmp_path):
    """An empty table, an all-NaN marker and an unknown partition are refused; starved regions are skipped."""
    empty = tmp_path / "empty.parquet"
    write_table(empty, make_table(np.zeros((0, 2)), np.zeros((0, 3)), [0]))
    with pytest.raises(FitError, match="no samples"):
        validate_file(
            empty, tmp_path / "r", _small_study(), selected=tmp_path / "s.json", workers=1
        )
    alpha = grid_alpha(9, 7)
    shapes = polynomial_shapes(alpha, 1)
    shapes[:, 3:6] = np.nan
    blind = tmp_path / "blind.parquet"
    write_table(blind, make_table(alpha, shapes, [3, 8]))
    with pytest.raises(FitError, match=r"marker\(s\) \[8\] are never observed"):
        validate_file(
            blind, tmp_path / "r", _small_study(), selected=tmp_path / "s.json", workers=1
        )
    with pytest.raises(FitError, match="unknown partition 'hexagon'"):
        StudyConfig(partitions=("grid", "hexagon"))
    data = data_for(alpha, polynomial_shapes(alpha, 1))
    starved = run_study(
        data, StudyConfig(folds=3, orders=(2,), partitions=("grid",), regions=(1, 6)), workers=1
    )
    assert starved.skipped and "needs at least 6" in starved.skipped[0]["reason"]


def test_validate_cli_refuses_a_missing_table_in_one_line(tmp_path, capsys):
    """softik validate on a missing table: exit 1 and one error line naming the fix."""
    from pipeline.cli import run

    assert (
        run(["validate", str(tmp_path / "none.parquet"), "--out", str(tmp_path / "r"), "--quiet"])
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run extract or import-csv first" in err[0]


def test_each_global_order_is_matched_with_the_fewest_local_regions_beating_it_in_ik():
    """Overtaking: per global order, the fewest first-order regions with a lower IK error, or none."""
    from pipeline.validate.report import _overtaking_section
    from pipeline.validate.summary import summarise

    ik = {(1, 1): 100.0, (1, 4): 30.0, (1, 16): 5.0, (2, 1): 20.0, (3, 1): 1.0, (2, 4): 0.5}
    rows = [
        {
            "partition": "grid",
            "order": order,
            "regions": regions,
            "target": "samples",
            "fold": fold,
            "forward_mean_mm": 1.0 / order,
            "forward_p95_mm": 2.0 / order,
            "ik_alpha_error": err + 0.1 * fold,
            "ik_residual_mm": 0.1,
            "fit_s": 0.01,
            "ik_query_s": 1e-5,
        }
        for (order, regions), err in ik.items()
        for fold in range(2)
    ]
    s = summarise(rows, 2)
    found = {r["order"]: r["local"] and r["local"]["regions"] for r in s.overtaking}
    assert found == {1: 4, 2: 16, 3: None}  # order 2 with 4 regions is not first order
    text = "\n".join(_overtaking_section(s))
    assert "| order 3 | 0.333 | 1.05 | none of the study's | – |" in text
    assert "divides the global forward error by 1.73" in text  # (1 / (1/3)) ** (1/2)
