"""The export stage: a chosen model → one self-contained IK bundle (``models/ik_bundle.npz``).

The source is either a model artifact (``models/NAME.model.npz``, from ``softik fit``) or the
selection ``models/selected.json`` written by ``softik validate``, which names the chosen
configuration and its input table; the configuration is then fitted on the whole table
(through :func:`pipeline.models.artifact.fit_file`, which skips the fit when its model file is
up to date) and its validation figures go into the bundle's provenance.

The bundle is written by :func:`pipeline.runtime._npz.write_npz`: deterministic bytes, no
pickle, the sha256 of every array in the manifest. Its manifest (schema
:data:`~pipeline.runtime.bundle.BUNDLE_SCHEMA` version
:data:`~pipeline.runtime.bundle.BUNDLE_SCHEMA_VERSION`) records marker ids and units, motor
limits, partition, order, normalisation, and provenance: the source's and the input table's
sha256, the fit configuration and params, the ``[export]`` params and the validation figures.
The same inputs give a byte-identical bundle; exporting again with unchanged inputs writes
nothing. The written bundle is loaded back with :class:`~pipeline.runtime.IKBundle` before
the stage reports success.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline._io import sha256_file
from pipeline.config import params_hash
from pipeline.config.export import ExportConfig
from pipeline.config.fit import FitTable
from pipeline.errors import BundleError, ConfigError
from pipeline.outputs import claim
from pipeline.runtime._npz import read_npz, write_npz
from pipeline.runtime.bundle import (
    BUNDLE_SCHEMA,
    BUNDLE_SCHEMA_VERSION,
    IKBundle,
)
from pipeline.runtime.model import LocalPolyModel

__all__ = [
    "SELECTION_SCHEMA",
    "SELECTION_SCHEMA_VERSION",
    "ExportResult",
    "export_bundle",
    "read_selection",
]


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_bundle` did.

    Attributes:
        out: The bundle file.
        up_to_date: True when ``out`` already held this export and nothing was written.
        regions: Number of regions R.
        order: Polynomial order k.
        partition: Partition kind.
        size_bytes: Size of the bundle file [bytes].
    """

    out: Path
    up_to_date: bool
    regions: int
    order: int
    partition: str
    size_bytes: int


SELECTION_SCHEMA = "softik.selected"
SELECTION_SCHEMA_VERSION = 1
"""The selection file ``validate`` writes (:func:`pipeline.validate.report.write_selected`) and
export reads."""
_SELECTION_KEYS = ("schema", "schema_version", "table", "table_sha256", "fit")


def read_selection(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read ``selected.json`` (schema ``softik.selected``, written by ``softik validate``).

    Its ``table`` and ``table_sha256`` name the input table, ``fit`` the full fit
    configuration; every other field (``cv``, ``select_by``, the chosen ``partition``,
    ``order`` and ``regions``, the study's ``provenance``) is kept as the validation figures.

    Returns:
        ``{"table": Path, "table_sha256": str | None, "config": dict, "validation": dict}``.

    Raises:
        ConfigError: The file is missing, not JSON, of another schema, or lacks the table or
            the configuration.
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as e:
        raise ConfigError(
            f"{p}: no such file; run softik validate first (it writes the selection)"
        ) from e
    except (OSError, ValueError) as e:
        raise ConfigError(f"{p}: not valid JSON ({e}); re-run softik validate") from e
    if not isinstance(data, dict) or data.get("schema", SELECTION_SCHEMA) != SELECTION_SCHEMA:
        raise ConfigError(
            f"{p}: not a softik selection (schema {SELECTION_SCHEMA!r}); re-run softik validate"
        )
    if data.get("schema_version", SELECTION_SCHEMA_VERSION) != SELECTION_SCHEMA_VERSION:
        raise ConfigError(
            f"{p}: selection schema version {data.get('schema_version')!r} is not supported; re-run softik validate"
        )
    table, config = data.get("table"), data.get("fit")
    if not isinstance(table, str) or not isinstance(config, dict):
        raise ConfigError(
            f"{p}: needs a 'table' path and a 'fit' configuration (found keys {sorted(data)}); re-run softik validate"
        )
    table_path = Path(table)
    if not table_path.is_absolute() and not table_path.is_file():
        table_path = (
            p.resolve().parent.parent / table
        )  # relative to the checkout that holds models/
    validation = {k: v for k, v in data.items() if k not in _SELECTION_KEYS}
    return {
        "table": table_path,
        "table_sha256": data.get("table_sha256"),
        "config": config,
        "validation": validation,
    }


def _model_source(
    source: Path, out: Path, fit: FitTable
) -> tuple[Path, dict[str, Any], dict[str, Any]]:
    """The model file to export, the source's provenance, and the validation figures."""
    if source.suffix == ".json":
        from pipeline.models.artifact import fit_file

        sel = read_selection(source)
        if not sel["table"].is_file():
            raise ConfigError(
                f"{source}: its table {sel['table']} does not exist; re-run the pipeline (make all)"
            )
        if sel["table_sha256"] and sha256_file(sel["table"]) != sel["table_sha256"]:
            raise ConfigError(
                f"{source}: the table {sel['table']} changed since validate chose this model; re-run softik validate"
            )
        cfg = dict(sel["config"])
        if cfg.get("grid_shape") is not None:
            cfg["grid_shape"] = tuple(cfg["grid_shape"])
        config = fit.config(**cfg)  # the selection's choice, with [fit]'s shared settings
        model_path = out.parent / f"{out.stem}.model.npz"
        fit_file(sel["table"], model_path, config, fit)
        prov = {"kind": "selection", "name": source.name, "sha256": sha256_file(source)}
        return model_path, prov, sel["validation"]
    if not source.is_file():
        raise BundleError(
            f"{source}: no such model; run softik fit (or softik validate for selected.json) first"
        )
    return source, {"kind": "model", "name": source.name, "sha256": sha256_file(source)}, {}


def export_bundle(
    source: str | os.PathLike[str],
    out: str | os.PathLike[str],
    export: ExportConfig | None = None,
    fit: FitTable | None = None,
) -> ExportResult:
    """Export the model named by ``source`` into the bundle ``out``.

    Args:
        source: ``models/selected.json`` or a ``models/NAME.model.npz``.
        out: The bundle to write, e.g. ``models/ik_bundle.npz``.
        export: How to export (``Params.export``: ``[export]``, which the bundle records);
            None: every default.
        fit: The ``[fit]`` settings (``Params.fit``), used when fitting a selection; None:
            every default.

    Raises:
        BundleError: The model file is missing, tampered or of an unknown version.
        ConfigError: Bad ``selected.json`` or unknown ``[export]`` keys.
    """
    source, out = Path(source), Path(out)
    config = export if export is not None else ExportConfig()
    with claim(out, "export"):
        return _export(source, out, config, fit if fit is not None else FitTable())


def _export(
    source: Path,
    out: Path,
    config: ExportConfig,
    fit: FitTable,
) -> ExportResult:
    """:func:`export_bundle` while holding ``out``."""
    model_path, source_prov, validation = _model_source(source, out, fit)
    model, model_manifest = LocalPolyModel.load(model_path)
    arrays, fields = model.to_arrays()
    provenance = {
        "source": source_prov,
        "model_sha256": sha256_file(model_path),
        "table_sha256": model_manifest.get("table_sha256"),
        "table_name": model_manifest.get("table_name"),
        "frame": model_manifest.get("frame"),
        "fit": model_manifest.get("fit"),
        "fit_params": model_manifest.get("params"),
        "fit_params_sha256": model_manifest.get("params_sha256"),
        "export_params": config.params,
        "export_params_sha256": params_hash(config.params),
        "train_rms_mm": model_manifest.get("train_rms_mm"),
        "region_samples": model_manifest.get("region_samples"),
        "validation": validation,
    }
    manifest = {
        "schema": BUNDLE_SCHEMA,
        "schema_version": BUNDLE_SCHEMA_VERSION,
        "model": fields,
        "marker_ids": fields["marker_ids"],
        "units": {**fields["units"], "residual": "mm", "objective": "m^2"},
        "motor_limits": fields["motor_limits"],
        "partition": fields["partition"],
        "order": fields["order"],
        "regions": fields["regions"],
        "normalisation": fields["normalisation"],
        "reach_tolerance_mm": config.reach_tolerance_mm,
        "provenance": provenance,
    }
    if out.is_file():
        try:
            _, old = read_npz(out)
        except BundleError:
            old = {}
        if {k: v for k, v in old.items() if k != "arrays"} == json.loads(json.dumps(manifest)):
            return ExportResult(
                out, True, model.n_regions, model.order, model.partition.kind, out.stat().st_size
            )
    write_npz(out, arrays, manifest)
    IKBundle.load(out)  # the bundle must load with the runtime alone
    return ExportResult(
        out, False, model.n_regions, model.order, model.partition.kind, out.stat().st_size
    )
