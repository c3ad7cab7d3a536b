"""``softik rig snapshot``: what the cameras see for one motor command, as PNG and JSON files."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common
from pipeline.cli.rig import rig_app


@rig_app.command("snapshot")
def snapshot(
    alpha: Annotated[
        str, typer.Option("--alpha", help="Motor positions [steps], comma-separated, e.g. 300,0.")
    ],
    out: Annotated[Path, typer.Option("--out", help="Folder for the PNG and JSON files.")],
    seed: _common.RigSeed = None,
    cameras: Annotated[
        int | None,
        typer.Option("--cameras", help="Number of cameras (1-4); default from params.toml."),
    ] = None,
    noise: Annotated[
        bool, typer.Option("--noise/--no-noise", help="Sensor noise on (default) or exact frames.")
    ] = True,
) -> None:
    """Render every camera's colour and depth for the finger at ALPHA and write them to OUT."""
    import copy

    from pipeline.rig.camera_setup import load_cameras, show_finger
    from pipeline.rig.finger import load_finger
    from pipeline.rig.snapshot import write_snapshot

    params = copy.deepcopy(_common.params())
    values = _common.parse_floats(alpha, "--alpha")
    if not noise:
        params.setdefault("cameras", {}).setdefault("noise", {})["enabled"] = False
    state = load_finger(params, seed=seed).solve(values)
    cams = load_cameras(params, seed=seed, count=cameras)
    show_finger(cams, state)
    frames = [c.capture() for c in cams]
    paths = write_snapshot(frames, out)
    for f, i in zip(frames, range(len(frames)), strict=True):
        valid = (f.depth > 0).mean()
        typer.echo(
            f"cam{i} {f.serial}: {f.intrinsics.width}x{f.intrinsics.height}, depth valid {valid:.1%}, scale {f.depth_scale:g} m/unit"
        )
    typer.echo(f"wrote {len(paths)} files to {out}")
