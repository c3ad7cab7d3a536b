"""The ``softik evaluate`` stage: a bundle and its shape table → the closed-loop report.

Reads the bundle (``models/ik_bundle.npz``), the shape table it was exported from (by default
``data/shapes/<the table named in the bundle's provenance>``, and it must be that very table:
its sha256 is checked against the bundle's), the ``[rig.*]`` tables (the perturbed robot),
``[fit]`` (for the global model) and ``[evaluate]``. Writes ``closed_loop.{md,png,json}`` into
the report folder as one set (validate's ``report.md`` there links them; evaluate never writes
into it). When neither the bundle,
the table nor those params changed, it does nothing and says so.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.config import params_hash
from pipeline.config.params import Params
from pipeline.errors import BundleError, ConfigError
from pipeline.evaluate.closed_loop import (
    ik_method,
    inputs_provenance,
    model_label,
    run_closed_loop,
)
from pipeline.evaluate.report import closed_loop_json, report_paths, write_report
from pipeline.outputs import set_is_current

__all__ = ["EvaluateResult", "evaluate", "homed_fingers", "table_of"]


@dataclass(frozen=True)
class EvaluateResult:
    """What :func:`evaluate` did.

    Attributes:
        report: The markdown report.
        up_to_date: True when the report was current and nothing ran.
        methods: Statistics per method (``bundle``, ``global``, ``oracle``), as in the JSON.
        targets: Number of targets.
    """

    report: Path
    up_to_date: bool
    methods: dict[str, Any]
    targets: int


def table_of(bundle_path: Path, manifest: dict[str, Any]) -> Path:
    """The shape table the bundle names, looked for in ``data/shapes`` beside ``models``.

    Raises:
        ConfigError: The bundle names no table, or it is not there.
    """
    name = (manifest.get("provenance") or {}).get("table_name")
    if not name:
        raise ConfigError(f"{bundle_path}: the bundle names no shape table; pass --table")
    for root in (Path("data/shapes"), bundle_path.resolve().parent.parent / "data" / "shapes"):
        if (root / name).is_file():
            return root / name
    raise ConfigError(
        f"{bundle_path}: its shape table {name!r} is not in data/shapes; pass --table"
    )


def homed_fingers(params: Params, table: Any) -> tuple[Any, Any]:
    """The real robot as the table's recording homed it, and the digital twin's simulator.

    When the recording homed its motors (its taut points are in the table's source), the
    instance takes commands counted from those points, and the twin counts from where its own
    model predicts homing lands (:func:`pipeline.evaluate.model_based.twin_home`). Otherwise
    both count from the exact taut points.

    Returns:
        (instance, nominal) :class:`pipeline.rig.finger.VirtualFinger` objects.
    """
    from pipeline.evaluate.model_based import twin_home
    from pipeline.rig.camera_setup import load_cameras
    from pipeline.rig.finger import load_finger

    home = ((table.metadata.get("source") or {}).get("home") or {}).get("offsets")
    finger = load_finger(params.rig, home=home)
    nominal = load_finger(params.rig, nominal=True)
    if home is not None:
        offsets = twin_home(nominal, load_cameras(params.cameras), params.record_config())
        nominal = load_finger(params.rig, nominal=True, home=offsets)
    return finger, nominal


def _current(path: Path, provenance: dict[str, Any]) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    same = isinstance(data, dict) and data.get("provenance") == json.loads(json.dumps(provenance))
    return data if same else None


def evaluate(
    bundle_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    params: Params,
    *,
    table_path: str | os.PathLike[str] | None = None,
    targets: int | None = None,
    seed: int | None = None,
    quiet: bool = True,
) -> EvaluateResult:
    """Run the closed-loop evaluation of ``bundle_path`` and write its report into ``out_dir``.

    Args:
        bundle_path: The IK bundle.
        out_dir: Report folder, e.g. ``reports/default``.
        params: The parameters (``[rig.*]``, ``[cameras*]``, ``[record]``, ``[fit]``,
            ``[evaluate]``).
        table_path: The bundle's shape table; default: the one its provenance names.
        targets: Override ``[evaluate] targets``.
        seed: Override ``[evaluate] seed``.
        quiet: No progress bar.

    Raises:
        BundleError: Missing or tampered bundle; a bundle of another robot, frame or table.
        ConfigError: Bad ``[evaluate]`` or ``[rig.*]`` params; the table cannot be found.
        TableError: The table is unreadable.
    """
    from pipeline._io import sha256_file
    from pipeline.runtime.bundle import IKBundle
    from pipeline.table import read_table

    bundle_path, out_dir = Path(bundle_path), Path(out_dir)
    bundle = IKBundle.load(bundle_path)
    table_path = (
        Path(table_path) if table_path is not None else table_of(bundle_path, bundle.manifest)
    )
    if not table_path.is_file():
        raise ConfigError(
            f"{table_path}: no such shape table; pass the table the bundle was exported from"
        )
    expected = (bundle.manifest.get("provenance") or {}).get("table_sha256")
    if expected and sha256_file(table_path) != expected:
        raise BundleError(
            f"{bundle_path} was not fitted on {table_path} (sha256 differs); pass the table it was "
            "exported from, or re-export the bundle"
        )
    config = params.evaluate_config(targets=targets, seed=seed)
    provenance = inputs_provenance(bundle_path, table_path, config, params)
    provenance["record_params_sha256"] = params_hash(params.table("record"))  # homing
    report = out_dir / "closed_loop.md"
    current = _current(out_dir / "closed_loop.json", provenance)
    if current is not None and set_is_current(
        "evaluate", out_dir, report_paths(out_dir), provenance
    ):
        return EvaluateResult(report, True, current["methods"], config.targets)
    table = read_table(table_path)
    finger, nominal = homed_fingers(params, table)
    result = run_closed_loop(
        bundle,
        table,
        finger,
        config,
        params.fit,
        nominal=nominal,
        name=str(bundle_path),
        quiet=quiet,
    )
    data = closed_loop_json(result, provenance)
    describe = (
        f"Bundle `{bundle_path.name}`: {model_label(bundle.manifest)}, IK by "
        f"{ik_method(bundle.manifest)}; "
        f"fitted on `{table_path.name}` ({table.n_samples} samples); robot instance "
        f"{finger.ground_truth.seed}, target seed {config.seed}."
    )
    write_report(out_dir, data, describe)
    return EvaluateResult(report, False, data["methods"], config.targets)
