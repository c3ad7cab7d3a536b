"""Closed-loop evaluation on the virtual rig: targets, oracle, the three methods, the stage."""

from __future__ import annotations

import json

import numpy as np
import pytest
from evaluate_problems import small_rig

from pipeline.cli import run
from pipeline.config.fit import config_from_params
from pipeline.config.params import Params
from pipeline.errors import BundleError, ConfigError
from pipeline.evaluate import (
    EvaluateConfig,
    draw_targets,
    ik_method,
    model_label,
    run_closed_loop,
    shape_vector,
    solve_oracle,
)
from pipeline.evaluate.truth_table import truth_table
from pipeline.export import export_bundle
from pipeline.models.artifact import fit_file
from pipeline.runtime import IKBundle
from pipeline.table import make_table, read_table, write_table


@pytest.fixture(scope="module")
def rig():
    return small_rig()


@pytest.fixture(scope="module")
def loop(rig):
    """Four targets through all three methods."""
    bundle = IKBundle.load(rig.bundle)
    return run_closed_loop(
        bundle, read_table(rig.table), rig.finger, EvaluateConfig(targets=4, seed=3)
    )


def test_targets_are_reachable_held_out_and_seeded(rig):
    """Targets are whole-step commands inside the motor box, not training commands, same for the same seed."""
    ids = list(rig.finger.spec.markers.ids)
    table = read_table(rig.table)
    a = draw_targets(rig.finger, ids, 3, seed=11, exclude=table.alpha)
    b = draw_targets(rig.finger, ids, 3, seed=11, exclude=table.alpha)
    np.testing.assert_array_equal(a.alpha, b.alpha)
    np.testing.assert_array_equal(a.shapes, b.shapes)
    assert np.all(a.alpha == np.rint(a.alpha)) and np.all(np.abs(a.alpha) <= 1000)
    train = {tuple(r) for r in table.alpha.tolist()}
    assert not any(tuple(r) in train for r in a.alpha.tolist())
    np.testing.assert_allclose(a.shapes[0], shape_vector(rig.finger.solve(a.alpha[0]), ids))
    np.testing.assert_allclose(a.tips, a.shapes[:, -3:])


def test_oracle_recovers_a_reachable_command_from_a_nearby_start(rig):
    """Started 40 steps away, the oracle finds the command that produced the target (both tendons taut)."""
    ids = list(rig.finger.spec.markers.ids)
    alpha = np.array([437.0, 300.0])
    state = rig.finger.solve(alpha)
    assert np.all(state.tensions > 0)  # a slack tendon would make many commands equivalent
    out = solve_oracle(rig.finger, ids, shape_vector(state, ids), alpha + [40.0, -30.0])
    np.testing.assert_array_equal(out.alpha, alpha)
    assert out.objective < 1e-20 and out.simulations < 40


def test_oracle_is_never_worse_than_the_bundle(loop):
    """The oracle starts from the bundle's answer and only improves: its errors stay below it."""
    bundle, oracle = loop.method("bundle"), loop.method("oracle")
    assert np.all(oracle.shape_mm <= bundle.shape_mm + 1e-9)
    assert oracle.shape_mm.max() < 0.05  # targets are reachable at whole steps


def test_model_based_ik_is_exact_on_the_nominal_robot(rig):
    """On a robot that is its nominal design, the digital twin reaches reachable targets as the oracle does."""
    from pipeline.evaluate.model_based import nominal_twin

    nominal = nominal_twin(rig.finger)
    assert nominal.ground_truth.actual is nominal.spec  # no perturbation left
    out = run_closed_loop(
        IKBundle.load(rig.bundle), read_table(rig.table), nominal, EvaluateConfig(targets=4, seed=3)
    )
    twin = out.method("model_based")
    assert twin.tip_mm.max() < 0.05 and twin.simulations > 0
    assert twin.label == "model-based (IK on the nominal simulator)"


def test_model_based_ik_knows_only_the_nominal_model(rig, loop):
    """The digital twin's commands depend on the goal and the nominal model alone, not on the bundle or the table."""
    from pipeline.evaluate.model_based import DigitalTwin, nominal_twin

    ids = list(rig.finger.spec.markers.ids)
    box = (np.array([-1000.0, -1000.0]), np.array([1000.0, 1000.0]))
    twin = DigitalTwin(nominal_twin(rig.finger), ids, box)
    np.testing.assert_array_equal(
        np.stack([twin.solve(g).alpha for g in loop.targets.shapes]),
        loop.method("model_based").alpha,
    )
    real = loop.method("model_based").tip_mm
    assert np.all(np.isfinite(real)) and real.max() > loop.method("oracle").tip_mm.max()


def test_bundle_error_is_within_its_fit_error_bound(loop, rig):
    """A noise-free 16-region first-order fit misses by less than 2 mm per marker in closed loop.

    The model's worst training residual on the grid is the scale of its error anywhere in the
    box; the closed loop adds the IK's choice of α and rounding to whole steps (20 um of tendon),
    so 2 mm (about 3x the model's largest training residual per marker on this grid) bounds it.
    """
    bundle = IKBundle.load(rig.bundle)
    table = read_table(rig.table)
    train = (
        np.linalg.norm((bundle.predict(table.alpha) - table.shapes).reshape(-1, 3), axis=1).max()
        * 1e3
    )
    errors = loop.method("bundle")
    assert errors.failed == 0
    assert errors.shape_mm.mean() < min(2.0, 3 * train + 0.1)
    assert np.all(np.isfinite(loop.method("global").shape_mm))


def test_evaluate_cli_writes_the_report_then_is_up_to_date(rig, tmp_path, capsys):
    """softik evaluate writes md, png and json, never touches validate's report.md, then does nothing."""
    out = tmp_path / "reports" / "default"
    out.mkdir(parents=True)
    (out / "report.md").write_text("# Validation\n\nfigures\n")
    argv = ["--params", str(rig.params), "evaluate", str(rig.bundle), "--table", str(rig.table),
            "--out", str(out), "--targets", "3", "--quiet"]  # fmt: skip
    assert run(argv) == 0
    text = (out / "closed_loop.md").read_text()
    assert "| oracle (IK on the simulator) |" in text and "closed_loop.png" in text
    assert "| bundle: 16 local first-order models (tree) |" in text
    assert "IK by an exact box-constrained QP per region" in text
    assert (out / "closed_loop.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((out / "closed_loop.json").read_text())
    assert set(data["methods"]) == {"bundle", "global", "model_based", "oracle"}
    assert data["targets"]["count"] == 3
    assert "| model-based (IK on the nominal simulator) |" in text
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert run(argv) == 0
    assert "is up to date" in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert (out / "report.md").read_text() == "# Validation\n\nfigures\n"


def test_bundle_label_says_what_the_bundle_holds_and_how_it_is_solved():
    """First-order tree bundles read as local first-order models with the exact QP; others by their order and solver."""
    first = {"partition": "tree", "regions": 33, "order": 1}
    assert model_label(first) == "33 local first-order models (tree)"
    assert ik_method(first) == "an exact box-constrained QP per region"
    fifth = {"partition": "tree", "regions": 5, "order": 5}
    assert model_label(fifth) == "5 local order-5 models (tree)"
    assert ik_method(fifth).startswith("projected Levenberg-Marquardt")
    assert (
        model_label({"partition": "grid", "regions": 1, "order": 5}) == "one global order-5 model"
    )
    assert "k-means" in ik_method({"partition": "kmeans", "regions": 9, "order": 1})


def test_missing_bundle_is_a_clear_error(rig, tmp_path, capsys):
    """A bundle that does not exist exits 1 with one line naming it."""
    assert (
        run(
            [
                "--params",
                str(rig.params),
                "evaluate",
                str(tmp_path / "none.npz"),
                "--out",
                str(tmp_path),
            ]
        )
        == 1
    )
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "none.npz" in err and "\n" not in err


def test_bundle_of_another_robot_is_refused(rig, tmp_path):
    """A bundle whose marker ids the virtual robot does not carry is refused before any solve."""
    table = read_table(rig.table)
    other = make_table(table.alpha, table.shapes, [10 + i for i in table.marker_ids], frame="cube",
                       motor_limits=table.motor_limits)  # fmt: skip
    write_table(tmp_path / "other.parquet", other)
    fit_file(
        tmp_path / "other.parquet", tmp_path / "other.model.npz", config_from_params({}, regions=1)
    )
    export_bundle(tmp_path / "other.model.npz", tmp_path / "other.npz")
    from pipeline.config import load_params
    from pipeline.evaluate import evaluate

    with pytest.raises(BundleError, match=r"marker ids \[10, 11, 12, 13, 14, 15\] do not match"):
        evaluate(
            tmp_path / "other.npz",
            tmp_path / "r",
            Params.of(load_params(rig.params)),
            table_path=tmp_path / "other.parquet",
        )


def test_table_the_bundle_was_not_fitted_on_is_refused(rig, tmp_path):
    """Passing a different shape table than the bundle's is an error naming both files."""
    from pipeline.config import load_params
    from pipeline.evaluate import evaluate

    table = read_table(rig.table)
    write_table(tmp_path / "sub.parquet", table.subset(np.arange(60)))
    with pytest.raises(BundleError, match="was not fitted on"):
        evaluate(
            rig.bundle,
            tmp_path / "r",
            Params.of(load_params(rig.params)),
            table_path=tmp_path / "sub.parquet",
        )
    with pytest.raises(ConfigError, match="unknown keys"):
        evaluate(
            rig.bundle, tmp_path / "r", Params.of({**load_params(rig.params), "evaluate": {"n": 3}})
        )


def test_truth_table_adds_seeded_noise(rig):
    """The truth table's noise is seeded and of the requested size."""
    a = np.array([[0.0, 0.0], [200.0, 0.0]] * 50)
    clean = truth_table(rig.finger, a)
    noisy = truth_table(rig.finger, a, noise_m=1e-3, seed=1)
    d = np.asarray(noisy.shapes) - np.asarray(clean.shapes)
    assert 0.8e-3 < d.std() < 1.2e-3
    np.testing.assert_array_equal(
        noisy.shapes, truth_table(rig.finger, a, noise_m=1e-3, seed=1).shapes
    )


def test_centerline_table_is_refused(rig):
    """A table of backbone stations (extract's centerline mode) is refused: the loop compares markers."""
    table = read_table(rig.table)
    meta = {**table.metadata, "params": {"values": {"extract": {"mode": "centerline"}}}}
    stations = make_table(table.alpha, table.shapes, list(table.marker_ids), frame="cube",
                          motor_limits=table.motor_limits, params=meta["params"])  # fmt: skip
    with pytest.raises(BundleError, match="centerline mode"):
        run_closed_loop(IKBundle.load(rig.bundle), stations, rig.finger, EvaluateConfig(targets=1))
