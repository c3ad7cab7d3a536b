"""Import shape data in the original learning-cube CSV layout into a softik shape table.

The layout published with the original learning-cube work (``erleben/pySoRo``): two
comma-separated files without a header, with the same number of rows, one sample a row.
``shapes``: 3·M columns, ``x, y, z`` of each marker in turn. ``alpha``: P columns of motor
positions in steps, or an index column (0..S-1 or 1..S) followed by the P columns. Every value
must be a finite number, and one a learning cube can produce (a coordinate within ±10 m, a
motor position within ±2³¹ steps); the first problem is reported with its file, line and column. Markers
get the ids 0..M-1 and every position counts as one observation; the split is ``grid``.
"""

from __future__ import annotations

import csv
import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline._io import sha256_file
from pipeline.errors import TableError
from pipeline.outputs import claim
from pipeline.table import (
    MAX_POSITION_M,
    MAX_STEPS,
    ShapeTable,
    make_table,
    read_metadata,
    read_table,
    write_table,
)

__all__ = ["UNITS", "ImportResult", "read_csv_matrix", "load_csv_table", "import_csv"]

UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}


@dataclass(frozen=True)
class ImportResult:
    """What :func:`import_csv` did.

    Attributes:
        out: The shape table written (or found up to date).
        up_to_date: True when ``out`` already held this import and nothing was written.
        samples: Number of samples S.
        motors: Number of motors P.
        markers: Number of markers M.
        index_column: True when the alpha file's first column was an index and was dropped.
    """

    out: Path
    up_to_date: bool
    samples: int
    motors: int
    markers: int
    index_column: bool


def read_csv_matrix(
    path: str | os.PathLike[str], bound: float = np.inf, unit: str = ""
) -> np.ndarray:
    """Read a header-less numeric CSV file into a float64 matrix, shape (rows, columns).

    Trailing blank lines are ignored.

    Args:
        path: The CSV file.
        bound: Largest magnitude a cell may have, in the file's ``unit``.
        unit: The unit of the cells, for the message (``steps``, ``mm``, ...).

    Raises:
        TableError: The file is missing or empty, a line has another number of columns than
            the first, or a cell is not a finite number (the message names file, line, column).
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            lines = list(csv.reader(fh))
    except FileNotFoundError as e:
        raise TableError(f"{path}: no such file") from e
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise TableError(f"{path}: not a readable CSV text file ({e})") from e
    while lines and not any(c.strip() for c in lines[-1]):
        lines.pop()
    if not lines:
        raise TableError(f"{path}: file holds no rows; expected one sample per line")
    width = len(lines[0])
    out = np.empty((len(lines), width), dtype=np.float64)
    for i, row in enumerate(lines):
        if len(row) != width:
            raise TableError(f"{path} line {i + 1}: {len(row)} columns, but line 1 has {width}")
        for j, cell in enumerate(row):
            try:
                value = float(cell)
            except ValueError:
                raise TableError(
                    f"{path} line {i + 1} column {j + 1}: {cell.strip()!r} is not a number"
                ) from None
            if not np.isfinite(value):
                raise TableError(
                    f"{path} line {i + 1} column {j + 1}: {cell.strip()!r} is not finite; every value must be a number"
                )
            if abs(value) > bound:
                raise TableError(
                    f"{path} line {i + 1} column {j + 1}: {cell.strip()} is beyond ±{bound:.10g} {unit}, "
                    "which no learning cube produces; check the file's units and columns"
                )
            out[i, j] = value
    return out


def _split_index(alpha: np.ndarray) -> tuple[np.ndarray, bool]:
    """Drop a leading index column (0..S-1 or 1..S) when there is one beside the motors."""
    if alpha.shape[1] >= 2:
        first = alpha[:, 0]
        s = alpha.shape[0]
        if np.array_equal(first, np.arange(s)) or np.array_equal(first, np.arange(1, s + 1)):
            return alpha[:, 1:], True
    return alpha, False


def load_csv_table(
    alpha_csv: str | os.PathLike[str],
    shapes_csv: str | os.PathLike[str],
    *,
    frame: str = "camera",
    units: str = "m",
) -> tuple[ShapeTable, bool]:
    """Parse and check the two CSV files into a :class:`ShapeTable` (positions in metres).

    Args:
        alpha_csv: Motor positions [steps], P columns or an index column then P.
        shapes_csv: Marker positions in ``units``, 3·M columns.
        frame: The frame the positions are given in (``camera`` or ``cube``).
        units: Unit of the positions: ``m``, ``cm`` or ``mm``.

    Returns:
        The table and whether an index column was dropped from the alpha file.
    """
    if units not in UNITS:
        raise TableError(f"unknown units {units!r}; use one of {sorted(UNITS)}")
    if frame not in ("camera", "cube"):
        raise TableError(f"unknown frame {frame!r}; use camera or cube")
    alpha, indexed = _split_index(read_csv_matrix(alpha_csv, MAX_STEPS, "steps"))
    shapes = read_csv_matrix(shapes_csv, MAX_POSITION_M / UNITS[units], units) * UNITS[units]
    if alpha.shape[0] != shapes.shape[0]:
        raise TableError(
            f"{alpha_csv} has {alpha.shape[0]} rows but {shapes_csv} has {shapes.shape[0]}; "
            "both need one row per sample"
        )
    if shapes.shape[1] % 3:
        raise TableError(
            f"{shapes_csv}: {shapes.shape[1]} columns is not 3 per marker (x, y, z); check the file"
        )
    source = {
        "kind": "learning-cube-csv",
        "alpha": {
            "name": Path(alpha_csv).name,
            "sha256": sha256_file(alpha_csv),
            "index_column": indexed,
        },
        "shapes": {
            "name": Path(shapes_csv).name,
            "sha256": sha256_file(shapes_csv),
            "units": units,
        },
    }
    source["sha256"] = _combined(source["alpha"]["sha256"], source["shapes"]["sha256"])
    m = shapes.shape[1] // 3
    table = make_table(
        alpha,
        shapes,
        list(range(m)),
        frame=frame,
        params={"frame": frame, "units": units},
        source=source,
    )
    return table, indexed


def _combined(*hashes: str) -> str:
    return hashlib.sha256("".join(hashes).encode("ascii")).hexdigest()


def _up_to_date(out: Path, source_sha256: str, recorded: dict[str, str]) -> ShapeTable | None:
    """The table at ``out`` if it holds exactly this import, else None."""
    if not out.is_file():
        return None
    try:
        meta = read_metadata(out)
        if (meta.get("source") or {}).get("sha256") != source_sha256 or meta.get(
            "params"
        ) != recorded:
            return None
        return read_table(out)
    except TableError:
        return None


def import_csv(
    alpha_csv: str | os.PathLike[str],
    shapes_csv: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    frame: str = "camera",
    units: str = "m",
) -> ImportResult:
    """Import the CSV pair into the shape table ``out``, unless it already holds this import.

    The table is up to date when its metadata records the same source hashes, frame and units.

    Raises:
        TableError: A CSV file is malformed (see :func:`read_csv_matrix`), the row counts
            differ, or the shapes do not have 3 columns per marker.
    """
    out = Path(out)
    with claim(out, "import-csv"):
        return _import(alpha_csv, shapes_csv, out, frame, units)


def _import(
    alpha_csv: str | os.PathLike[str],
    shapes_csv: str | os.PathLike[str],
    out: Path,
    frame: str,
    units: str,
) -> ImportResult:
    """:func:`import_csv` while holding ``out``."""
    table = None
    if Path(alpha_csv).is_file() and Path(shapes_csv).is_file():
        wanted = _combined(sha256_file(alpha_csv), sha256_file(shapes_csv))
        table = _up_to_date(out, wanted, {"frame": frame, "units": units})
    up_to_date = table is not None
    if table is None:
        table, _ = load_csv_table(alpha_csv, shapes_csv, frame=frame, units=units)
        write_table(out, table)
    indexed = bool(table.metadata["source"]["alpha"]["index_column"])
    return ImportResult(
        out, up_to_date, table.n_samples, table.alpha.shape[1], len(table.marker_ids), indexed
    )
