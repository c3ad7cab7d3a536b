"""``softik import-csv``: shape data in the original learning-cube CSV layout → shape table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app


@app.command("import-csv")
def import_csv(
    alpha: Annotated[
        Path,
        typer.Option(
            "--alpha", help="Motor positions [steps]: P columns, or an index column then P."
        ),
    ],
    shapes: Annotated[
        Path,
        typer.Option(
            "--shapes", help="Marker positions: 3 columns (x, y, z) per marker, no header."
        ),
    ],
    out: Annotated[
        Path, typer.Option("--out", help="Shape table to write, e.g. data/shapes/finger.parquet.")
    ],
    frame: Annotated[
        str, typer.Option("--frame", help="Frame of the positions: camera or cube.")
    ] = "camera",
    units: Annotated[
        str, typer.Option("--units", help="Units of the positions: m, cm or mm.")
    ] = "m",
) -> None:
    """Import an alpha/shapes CSV pair (one sample a row) into a Parquet shape table."""
    from pipeline.import_csv import import_csv as run_import

    result = run_import(alpha, shapes, out, frame=frame, units=units)
    index = " (first alpha column was an index, dropped)" if result.index_column else ""
    _common.echo_outcome(
        out,
        result.up_to_date,
        f"{result.samples} samples",
        f"wrote {out}: {result.samples} samples, {result.motors} motors, {result.markers} markers{index}",
    )
