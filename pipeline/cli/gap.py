"""``softik gap``: the reality gap swept over instance spreads → reality_gap.{json,png}."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app


@app.command("gap")
def gap(
    out: Annotated[Path, typer.Option("--out", help="Report folder.")] = Path("reports/default"),
    quiet: _common.Quiet = False,
) -> None:
    """Per [evaluate.gap] scale: record, extract, fit, export and close the loop; bundle against the digital twin."""
    from pipeline.evaluate.gap import GAP_METHODS, reality_gap

    result = reality_gap(_common.params(), out, quiet=quiet)
    typer.echo(f"wrote {result.json} and {result.png.name}: {len(result.rows)} scales")
    typer.echo(f"{'tip error [mm], median / p95':<30}" + "".join(f"{m:>22}" for m in GAP_METHODS))
    for row in result.rows:
        cells = "".join(
            f"{row['methods'][m]['tip_mm']['median']:>13.3f} /{row['methods'][m]['tip_mm']['p95']:>7.3f}"
            for m in GAP_METHODS
        )
        typer.echo(f"{'scale ' + format(row['scale'], 'g'):<30}{cells}")
