"""The rest of the chain at P = 3 on the three-tendon finger: validate (Fig. 5), export, the
closed loop of evaluate and ``softik solve --tip``, through the CLI.

The shape table is the simulator's truth on a 5 x 5 x 5 grid over params-three.toml's motor
box (extraction at P = 3 is tests/test_three.py's); the validate study and the closed loop are
cut down to what these tests check, and the solver's warm-start lattice is widened to the
grid's spacing, so the whole chain takes seconds.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import run
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.evaluate.truth_table import grid_commands, truth_table
from pipeline.rig import VirtualFinger, load_finger
from pipeline.table import write_table

EDITS = {
    "anchor_spacing = 100": "anchor_spacing = 125",
    "steps = 24": "steps = 12",
    "orders = [1, 2, 3]": "orders = [1, 2]",
    "regions = [1, 3, 8, 13, 27, 33, 46, 64, 84, 125]": "regions = [1, 8]",
    "folds = 5": "folds = 3",
    'partitions = ["grid", "tree"]': 'partitions = ["tree"]',
    'targets = ["samples", "spline"]': 'targets = ["samples"]',
    'peers = ["rbf"]': "peers = []",
    "targets = 100": "targets = 6",
    "model_grid = 5": "model_grid = 3",
    "global_order = 5": "global_order = 2",
}
"""params-three.toml lines replaced for the small chain (each must be there)."""


@dataclass(frozen=True)
class Chain:
    """The small P = 3 checkout: its params, bundle, report folder and simulator."""

    root: Path
    params: Path
    bundle: Path
    reports: Path
    finger: VirtualFinger


@pytest.fixture(scope="module")
def chain(repo_root, tmp_path_factory) -> Chain:
    """Truth table -> validate -> export -> evaluate on the three-tendon finger, via the CLI."""
    root = tmp_path_factory.mktemp("three-chain")
    text = (repo_root / "params-three.toml").read_text(encoding="utf-8")
    for old, new in EDITS.items():
        assert text.count(old) == 1, f"params-three.toml line {old!r} changed"
        text = text.replace(old, new)
    params_path = root / "params.toml"
    params_path.write_text(text, encoding="utf-8")
    finger = load_finger(Params.of(load_params(params_path)).rig)
    table = root / "data" / "shapes" / "three.parquet"
    table.parent.mkdir(parents=True)
    write_table(table, truth_table(finger, grid_commands(finger, (5, 5, 5))))
    reports, selected = root / "reports" / "three", root / "models" / "three.selected.json"
    bundle = root / "models" / "three_bundle.npz"
    cwd = Path.cwd()
    os.chdir(root)
    try:
        base = ["--params", str(params_path)]
        validate = ["validate", str(table), "--out", str(reports), "--selected", str(selected)]
        assert run([*base, *validate, "--quiet"]) == 0
        assert run([*base, "export", "--model", str(selected), "--out", str(bundle)]) == 0
        assert run([*base, "evaluate", str(bundle), "--out", str(reports), "--quiet"]) == 0
    finally:
        os.chdir(cwd)
    return Chain(root, params_path, bundle, reports, finger)


def test_validate_draws_fig5_and_selects_a_three_motor_model(chain):
    """fig5.png is a PNG; the selection and the exported bundle drive three motors."""
    from pipeline.runtime import IKBundle

    assert (chain.reports / "fig5.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "fig5.png" in (chain.reports / "report.md").read_text(encoding="utf-8")
    ik = IKBundle.load(chain.bundle)
    assert ik.n_motors == 3 and ik.manifest["order"] == 1
    assert np.array_equal(ik.lower, [0, 0, 0]) and np.array_equal(ik.upper, [500, 500, 500])


def test_the_closed_loop_runs_every_method_at_p3(chain):
    """closed_loop.json scores bundle, global, model_based and oracle on the targets, and the
    oracle is at least as close as the bundle (it solves IK on the robot itself)."""
    out = json.loads((chain.reports / "closed_loop.json").read_text(encoding="utf-8"))
    methods = out["methods"]
    assert set(methods) == {"bundle", "global", "model_based", "oracle"}
    for m in methods.values():
        assert np.isfinite(m["shape_mm"]["median"]) and np.isfinite(m["tip_mm"]["median"])
    assert methods["oracle"]["shape_mm"]["median"] <= methods["bundle"]["shape_mm"]["median"] + 1e-9
    assert methods["bundle"]["shape_mm"]["median"] < 2.0


def test_solve_tip_reaches_a_reachable_tip_on_the_robot(chain, capsys):
    """`softik solve --tip` at a tip the robot reaches answers three whole-step motor positions
    that put the real (simulated) tip within 2 mm of it."""
    tip_id = chain.finger.spec.markers.ids[-1]
    goal = chain.finger.solve([400, 100, 250]).marker(tip_id).center
    tip = ",".join(f"{v:.6f}" for v in goal)
    assert run(["solve", str(chain.bundle), "--tip", tip, "--round", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    alpha = np.array(out["alpha"])
    assert alpha.shape == (3,) and np.array_equal(alpha, np.round(alpha))
    reached = chain.finger.solve(alpha).marker(tip_id).center
    assert np.linalg.norm(reached - goal) < 2e-3
