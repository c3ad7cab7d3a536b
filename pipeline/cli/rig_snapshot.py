"""``softik rig snapshot``: what the cameras see now, as PNG and JSON files.

With the virtual cameras, the finger is first posed at ``--alpha``; real cameras (or
RealSense recordings) are captured as they are, and no motor moves.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common
from pipeline.cli.rig import rig_app


@rig_app.command("snapshot")
def snapshot(
    out: Annotated[Path, typer.Option("--out", help="Folder for the PNG and JSON files.")],
    alpha: Annotated[
        str | None,
        typer.Option(
            "--alpha",
            help="Motor positions [steps] of the virtual finger, comma-separated, e.g. 300,0 "
            "(virtual cameras only).",
        ),
    ] = None,
    seed: _common.RigSeed = None,
    cameras: Annotated[
        int | None,
        typer.Option("--cameras", help="Number of cameras (1-4); default from params.toml."),
    ] = None,
    noise: Annotated[
        bool,
        typer.Option(
            "--noise/--no-noise", help="Virtual sensor noise on (default) or exact frames."
        ),
    ] = True,
) -> None:
    """Write every camera's current colour and depth to OUT (the virtual finger posed at ALPHA)."""
    from pipeline.errors import ConfigError
    from pipeline.rig.camera_setup import load_cameras, show_finger
    from pipeline.rig.snapshot import write_snapshot

    params = _common.params()
    if cameras is not None:
        params = params.replace("cameras", count=cameras)
    virtual = params.cameras.backend == "virtual"
    if virtual and alpha is None:
        raise ConfigError(
            "softik rig snapshot: the virtual cameras need --alpha (motor positions [steps], e.g. 300,0)"
        )
    if not virtual and alpha is not None:
        raise ConfigError(
            "softik rig snapshot: --alpha poses the virtual finger only; real cameras are captured "
            "as they are and no motor moves, so leave --alpha out"
        )
    state = None
    if virtual:
        from pipeline.rig.finger import load_finger

        values = _common.parse_floats(alpha, "--alpha")
        if not noise:
            params = params.replace("cameras.noise", enabled=False)
        state = load_finger(params.rig, seed=seed).solve(values)
    cams = load_cameras(params.cameras, seed=seed)
    try:
        if state is not None:
            show_finger(cams, state)
        frames = [c.capture() for c in cams]
    finally:
        for c in cams:
            c.close()
    paths = write_snapshot(frames, out)
    for i, f in enumerate(frames):
        valid = (f.depth > 0).mean()
        typer.echo(
            f"cam{i} {f.serial}: {f.intrinsics.width}x{f.intrinsics.height}, depth valid {valid:.1%}, scale {f.depth_scale:g} m/unit"
        )
    typer.echo(f"wrote {len(paths)} files to {out}")
