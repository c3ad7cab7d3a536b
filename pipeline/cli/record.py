"""``softik record``: sweep the plan on the rig and write an MCAP recording."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app


@app.command("record")
def record_command(
    out: Annotated[Path, typer.Option("--out", help="Recording to write, data/raw/NAME.mcap.")],
    grid: Annotated[
        int | None,
        typer.Option(
            "--grid",
            help="Levels per motor across its limits (default: record.grid in params.toml).",
        ),
    ] = None,
    random: Annotated[
        int | None,
        typer.Option(
            "--random", help="Uniform random validation samples (default: record.random)."
        ),
    ] = None,
    cameras: Annotated[
        int | None, typer.Option("--cameras", help="Number of cameras (default: cameras.count).")
    ] = None,
    seed: _common.RigSeed = None,
    force: Annotated[
        bool, typer.Option("--force", help="Replace a finished recording of other parameters.")
    ] = False,
    quiet: _common.Quiet = False,
) -> None:
    """Record the sampling plan: command the motors, wait, capture RGB-D frames, log it all to MCAP.

    An interrupted run resumes where it stopped when run again with the same arguments.
    """
    from pipeline.record import record

    r = record(
        _common.params(),
        out,
        grid=grid,
        random=random,
        cameras=cameras,
        seed=seed,
        force=force,
        quiet=quiet,
    )
    mb = r.size / 1e6
    resumed = f", {r.resumed} resumed" if r.resumed else ""
    _common.echo_outcome(
        r.out,
        r.up_to_date,
        f"{r.samples} samples, {mb:.1f} MB",
        f"recorded {r.recorded} samples{resumed} in {r.seconds:.1f} s -> {r.out} "
        f"({r.samples} samples, {mb:.1f} MB, {mb / r.samples:.2f} MB/sample)",
    )
