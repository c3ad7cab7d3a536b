"""``softik validate`` as a library call: table in, reports and the selection out, idempotently.

Reads the shape table, runs the study (:mod:`pipeline.validate.study`) and writes
``OUT/cv.csv``, ``OUT/fig5.png``, ``OUT/report.md`` and the selection (default
``models/selected.json``). The selection records the study's provenance (table sha256, the
study and fit configuration, the selection's metric and allowed orders, and their hash); when
it matches and every output exists, the study is up to date and nothing runs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline._io import sha256_file
from pipeline.config import params_hash
from pipeline.models import FitData
from pipeline.table import read_table
from pipeline.validate.figure import write_fig5
from pipeline.validate.report import write_cv_csv, write_report, write_selected
from pipeline.validate.study import StudyConfig, run_study
from pipeline.validate.summary import Selection, Summary, summarise

if TYPE_CHECKING:
    from pipeline.cluster import ClusterConfig

__all__ = ["ValidateResult", "validate_file"]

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


def _is_up_to_date(out_dir: Path, selected: Path, provenance: dict[str, Any]) -> bool:
    if not selected.is_file() or not all((out_dir / name).is_file() for name in OUTPUTS):
        return False
    try:
        doc = json.loads(selected.read_text())
    except (OSError, ValueError):
        return False
    return doc.get("provenance") == json.loads(json.dumps(provenance))


def validate_file(
    table_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    config: StudyConfig,
    *,
    selected: str | os.PathLike[str] = "models/selected.json",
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
    out_dir, selected = Path(out_dir), Path(selected)
    selection = selection if selection is not None else Selection()
    allowed = selection.allowed(config.orders)
    table_sha = sha256_file(table_path) if Path(table_path).is_file() else ""
    provenance = _provenance(table_sha, config, selection.select_by, allowed)
    if table_sha and _is_up_to_date(out_dir, selected, provenance):
        return ValidateResult(True, out_dir, selected, None, 0.0, 0, 0, 0)
    data = FitData.from_table(read_table(table_path))
    result = run_study(data, config, workers, progress, cluster)
    summary = summarise(result.rows, config.folds, selection, result.peers)
    write_cv_csv(out_dir / "cv.csv", result)
    write_fig5(
        out_dir / "fig5.png",
        summary,
        f"{Path(table_path).name}: {config.folds}-fold cross-validation",
    )
    write_report(
        out_dir / "report.md",
        summary,
        result,
        table=str(table_path),
        table_sha256=table_sha,
        folds=config.folds,
        selected_path=str(selected),
    )
    write_selected(selected, summary, config.fit.to_json(), str(table_path), table_sha, provenance)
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
