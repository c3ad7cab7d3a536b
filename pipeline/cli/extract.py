"""``softik extract``: an MCAP recording → the shape table (``data/shapes/NAME.parquet``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app


@app.command("extract")
def extract(
    recording: Annotated[
        str,
        typer.Argument(
            help="Recording: a path such as data/raw/default.mcap, or an fsspec URL (file://, s3://)."
        ),
    ],
    out: Annotated[
        Path, typer.Option("--out", help="Shape table to write, e.g. data/shapes/default.parquet.")
    ],
    mode: Annotated[
        str | None, typer.Option("--mode", help="markers or centerline (default: [extract] mode).")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers", help="Worker processes (default: [compute] workers; 0 = all cores)."
        ),
    ] = None,
    scheduler: Annotated[str | None, _common.scheduler_option()] = None,
    quiet: _common.Quiet = False,
) -> None:
    """Extract one shape vector per sample: register the cameras, find the markers, fuse them."""
    from pipeline.extract.cli_support import print_summary, run_from_params

    params = _common.params()
    summary = run_from_params(
        recording, out, params, mode=mode, workers=workers, scheduler=scheduler, quiet=quiet
    )
    print_summary(summary, out)
