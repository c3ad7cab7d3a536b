"""The model artifact ``models/NAME.model.npz``: fit a shape table and save it, idempotently.

The file is written by :meth:`pipeline.runtime.model.LocalPolyModel.save` (deterministic
``.npz``, no pickle) with a manifest that adds to the model's own fields: the fit
configuration, the ``[fit]`` params and their hash, the input table's sha256 and per-region
sample counts. Refitting with the same table, configuration and params does nothing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline._io import sha256_file
from pipeline.config import params_hash
from pipeline.config.fit import FitTable
from pipeline.errors import BundleError
from pipeline.models.fit import FitConfig, FitData, fit_model
from pipeline.outputs import claim
from pipeline.runtime._npz import read_npz
from pipeline.runtime.model import LocalPolyModel
from pipeline.table import read_table

__all__ = ["FitResult", "fit_file", "fit_provenance"]


@dataclass(frozen=True)
class FitResult:
    """What :func:`fit_file` did.

    Attributes:
        out: The model file.
        up_to_date: True when ``out`` already held this fit and nothing was written.
        regions: Number of regions R.
        order: Polynomial order k.
        train_rms_mm: Root-mean-square training error per marker position [mm].
    """

    out: Path
    up_to_date: bool
    regions: int
    order: int
    train_rms_mm: float


def fit_provenance(table_sha256: str, config: FitConfig, fit: FitTable) -> dict[str, Any]:
    """The manifest fields that decide whether a model file is up to date (the ``[fit]``
    table as given, and its hash)."""
    recorded = fit.params
    return {
        "table_sha256": table_sha256,
        "fit": config.to_json(),
        "params": recorded,
        "params_sha256": params_hash(recorded),
    }


def _rms_mm(model: LocalPolyModel, data: FitData) -> float:
    err = model.predict(data.alpha) - data.shapes
    d = np.linalg.norm(err.reshape(err.shape[0], -1, 3), axis=2)
    return float(np.sqrt(np.nanmean(d**2)) * 1000.0)


def fit_file(
    table_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    config: FitConfig,
    fit: FitTable | None = None,
) -> FitResult:
    """Fit the shape table at ``table_path`` with ``config`` and write the model to ``out``.

    Args:
        table_path: The shape table.
        out: The model file, ``models/NAME.model.npz``.
        config: The model's choice and settings (``Params.fit_config(...)``).
        fit: The ``[fit]`` table the model records, as given (``Params.fit``; None: empty).

    Raises:
        TableError: The table is unreadable.
        FitError: The fit is impossible (see :func:`pipeline.models.fit.fit_model`).
    """
    out = Path(out)
    with claim(out, "fit"):
        return _fit(table_path, out, config, fit if fit is not None else FitTable())


def _fit(
    table_path: str | os.PathLike[str], out: Path, config: FitConfig, fit: FitTable
) -> FitResult:
    """:func:`fit_file` while holding ``out``."""
    provenance = fit_provenance(
        sha256_file(table_path) if Path(table_path).is_file() else "", config, fit
    )
    if out.is_file():
        try:
            _, manifest = read_npz(out)
        except BundleError:
            manifest = {}
        if all(manifest.get(k) == v for k, v in provenance.items()):
            return FitResult(
                out,
                True,
                int(manifest["regions"]),
                int(manifest["order"]),
                float(manifest["train_rms_mm"]),
            )
    table = read_table(table_path)
    data = FitData.from_table(table)
    model = fit_model(data, config)
    counts = np.bincount(model.region_of(data.alpha), minlength=model.n_regions)
    rms = _rms_mm(model, data)
    extra = {
        **provenance,
        "table_name": Path(table_path).name,
        "frame": table.metadata.get("frame"),
        "region_samples": counts.tolist(),
        "train_rms_mm": rms,
    }
    model.save(out, extra)
    return FitResult(out, False, model.n_regions, model.order, rms)
