"""``softik fit``: a shape table → a local polynomial model (``models/NAME.model.npz``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app


def parse_regions(text: str) -> tuple[int, tuple[int, ...] | None]:
    """``"43"`` → (43, None); ``"7x7"`` → (49, (7, 7))."""
    from pipeline.errors import ConfigError

    try:
        if "x" in text.lower():
            shape = tuple(int(v) for v in text.lower().split("x"))
            if min(shape) < 1:
                raise ValueError
            count = 1
            for v in shape:
                count *= v
            return count, shape
        count = int(text)
        if count < 1:
            raise ValueError
        return count, None
    except ValueError as e:
        raise ConfigError(
            f"--regions must be a count like 43 or a grid like 7x7; got {text!r}"
        ) from e


@app.command("fit")
def fit(
    table: Annotated[Path, typer.Argument(help="Shape table, e.g. data/shapes/finger.parquet.")],
    out: Annotated[
        Path, typer.Option("--out", help="Model file to write, e.g. models/finger.model.npz.")
    ],
    order: Annotated[
        int, typer.Option("--order", help="Polynomial order k of every region, 1-5.")
    ] = 1,
    partition: Annotated[str, typer.Option("--partition", help="grid, kmeans or tree.")] = "tree",
    regions: Annotated[
        str, typer.Option("--regions", help="Number of regions R, or a grid AxB.")
    ] = "1",
    target: Annotated[
        str,
        typer.Option(
            "--target",
            help="Fit the regions to the samples, or to a thin-plate spline of them (spline).",
        ),
    ] = "samples",
) -> None:
    """Fit local polynomial models over a partition of the motor box ([fit] in params.toml)."""
    from pipeline.models.artifact import fit_file

    p = _common.params()
    count, shape = parse_regions(regions)
    config = p.fit_config(
        order=order, partition=partition, regions=count, grid_shape=shape, target=target
    )
    result = fit_file(table, out, config, p.fit)
    _common.echo_outcome(
        out,
        result.up_to_date,
        f"{result.regions} regions, order {result.order}",
        f"wrote {out}: {partition}, {result.regions} regions, order {result.order}"
        f"{', fitted to the spline' if target == 'spline' else ''}, "
        f"training RMS {result.train_rms_mm:.3f} mm per marker",
    )
