"""A small rig for closed-loop tests: a truth table, a first-order bundle, built once per session.

The table is an 11 x 11 grid of noise-free marker centres from the perturbed robot, 200 steps
apart; the rig's params widen the simulator's warm-start lattice to the same 200 steps
(``[rig.solver] anchor_spacing``), so every grid command is a lattice point, and halve the
shooting steps; the table then takes a few seconds. Table and closed loop use the same simulator,
so its coarser discretisation changes nothing the tests check. The bundle is a 16-region first-order tree fitted on it and exported through the
real export stage.
"""

from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from pipeline.config import load_params
from pipeline.config.export import export_config
from pipeline.config.fit import config_from_params, fit_table
from pipeline.config.params import Params
from pipeline.evaluate.truth_table import grid_commands, truth_table
from pipeline.export import export_bundle
from pipeline.models.artifact import fit_file
from pipeline.rig import VirtualFinger, load_finger
from pipeline.table import write_table

REPO = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class SmallRig:
    """Paths of the small rig's files (a checkout-like folder) and its simulator."""

    root: Path
    params: Path
    table: Path
    bundle: Path
    finger: VirtualFinger


@functools.lru_cache(maxsize=1)
def small_rig() -> SmallRig:
    """Build the small rig once (about 10 s); later calls return the same folder."""
    root = Path(tempfile.mkdtemp(prefix="softik-eval-"))
    atexit.register(shutil.rmtree, root, True)  # removed when the test session ends
    params_path = root / "params.toml"
    text = (REPO / "params.toml").read_text(encoding="utf-8")
    text = text.replace("anchor_spacing = 100", "anchor_spacing = 200").replace(
        "steps = 24", "steps = 12"
    )
    params_path.write_text(text, encoding="utf-8")
    params = load_params(params_path)
    solver = params["rig"]["solver"]
    assert (solver["anchor_spacing"], solver["steps"]) == (200, 12), (
        "params.toml's [rig.solver] lines changed"
    )
    finger = load_finger(Params.of(params).rig)
    table = root / "data" / "shapes" / "truth.parquet"
    table.parent.mkdir(parents=True)
    write_table(table, truth_table(finger, grid_commands(finger, (11, 11))))
    model = root / "models" / "truth.model.npz"
    model.parent.mkdir(parents=True)
    fit_params = dict(params.get("fit", {}))
    fit_file(
        table,
        model,
        config_from_params(fit_params, order=1, partition="tree", regions=16),
        fit_table(fit_params),
    )
    bundle = root / "models" / "ik_bundle.npz"
    export_bundle(model, bundle, export_config(params.get("export", {})))
    return SmallRig(root, params_path, table, bundle, finger)
