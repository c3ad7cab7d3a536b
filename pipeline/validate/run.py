"""``softik validate`` as a library call: table in, reports and the selection out, idempotently.

Reads the shape table, runs the study (:mod:`pipeline.validate.study`) and writes
``OUT/cv.csv``, ``OUT/fig5.png``, ``OUT/report.md`` and the selection (default
``models/NAME.selected.json`` for the table ``NAME.parquet``, ``models/selected.json`` for
``default.parquet``: the selection follows the table, so validating another table never
replaces the default pipeline's) as one set
(:func:`pipeline.outputs.write_set`, manifest ``OUT/.softik-validate.json``). The manifest
records the study's provenance (table sha256, the study and fit configuration, the selection's
metric and allowed orders, and their hash) and every file's sha256; when both match, the study
is up to date and nothing runs. A set torn by a kill never matches.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline._io import sha256_file
from pipeline.config import params_hash
from pipeline.models import FitData
from pipeline.outputs import set_is_current, write_set
from pipeline.table import read_table
from pipeline.validate.figure import fig5_png
from pipeline.validate.report import cv_csv_text, report_text, selected_text
from pipeline.validate.study import StudyConfig, run_study
from pipeline.validate.summary import Selection, Summary, summarise

if TYPE_CHECKING:
    from pipeline.cluster import ClusterConfig

__all__ = ["ValidateResult", "default_selected", "validate_file"]

OUTPUTS = ("cv.csv", "fig5.png", "report.md")


@dataclass(frozen=True)
class ValidateResult:
    """What :func:`validate_file` did.

    Attributes:
        up_to_date: True when nothing had to run.
        out_dir: The report folder.
        selected: The selection file.
        summary: The study's summary (None when up to date).
        seconds: Wall time of the study [s] (0 when up to date).
        rows: Scored (configuration, fold) and (peer, fold) pairs (the rows of cv.csv).
        skipped: Configurations that could not be fitted.
        workers: Local worker processes used (0 on a Dask cluster).
    """

    up_to_date: bool
    out_dir: Path
    selected: Path
    summary: Summary | None
    seconds: float
    rows: int
    skipped: int
    workers: int


def _provenance(
    table_sha256: str, config: StudyConfig, select_by: str, select_orders: tuple[int, ...]
) -> dict[str, Any]:
    study = asdict(config)
    study["fit"] = config.fit.to_json()
    study["select_by"] = select_by
    study["select_orders"] = list(select_orders)
    return {"table_sha256": table_sha256, "study": study, "study_sha256": params_hash(study)}


def default_selected(table_path: str | os.PathLike[str]) -> Path:
    """The selection validate writes for ``data/shapes/NAME.parquet``: ``models/NAME.selected.json``,
    except ``models/selected.json`` (what export reads by default) for the default table."""
    stem = Path(table_path).stem
    return Path("models") / ("selected.json" if stem == "default" else f"{stem}.selected.json")


def _outputs(out_dir: Path, selected: Path) -> list[Path]:
    return [*(out_dir / name for name in OUTPUTS), selected]


def validate_file(
    table_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    config: StudyConfig,
    *,
    selected: str | os.PathLike[str] | None = None,
    selection: Selection | None = None,
    workers: int = 0,
    progress: Callable[[int, int], Any] | None = None,
    cluster: ClusterConfig | None = None,
) -> ValidateResult:
    """Cross-validate the table at ``table_path``; write the reports and the selection.

    ``selection`` (default: lowest mean forward error among first-order configurations) picks
    the configuration written to ``selected``. With ``cluster``, the study's tasks run on that
    Dask cluster; this process still reads the table and writes every output, so the workers
    need no access to either.

    Raises:
        TableError: The table is unreadable.
        FitError: The table is empty or a marker is never observed.
        ConfigError: The selection names an order the study does not compare (raised before
            the study runs), or no configuration of an allowed order could be scored on
            every fold.
    """
    out_dir = Path(out_dir)
    selected = Path(selected) if selected is not None else default_selected(table_path)
    selection = selection if selection is not None else Selection()
    allowed = selection.allowed(config.orders)
    table_sha = sha256_file(table_path) if Path(table_path).is_file() else ""
    provenance = _provenance(table_sha, config, selection.select_by, allowed)
    paths = _outputs(out_dir, selected)
    if table_sha and set_is_current("validate", out_dir, paths, provenance):
        return ValidateResult(True, out_dir, selected, None, 0.0, 0, 0, 0)
    data = FitData.from_table(read_table(table_path))
    result = run_study(data, config, workers, progress, cluster)
    summary = summarise(result.rows, config.folds, selection, result.peers)
    title = f"{Path(table_path).name}: {config.folds}-fold cross-validation"
    report = report_text(
        summary,
        result,
        table=str(table_path),
        table_sha256=table_sha,
        folds=config.folds,
        selected_path=str(selected),
    )
    fit = config.fit.to_json()
    files = {
        out_dir / "cv.csv": cv_csv_text(result).encode("utf-8"),
        out_dir / "fig5.png": fig5_png(summary, title),
        out_dir / "report.md": report.encode("utf-8"),
        selected: selected_text(summary, fit, str(table_path), table_sha, provenance).encode(),
    }
    write_set("validate", out_dir, files, provenance)
    return ValidateResult(
        False,
        out_dir,
        selected,
        summary,
        result.seconds,
        len(result.rows) + len(result.peers),
        len(result.skipped),
        result.workers,
    )
