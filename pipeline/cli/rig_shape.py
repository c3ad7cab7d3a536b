"""``softik rig shape``: the virtual finger's static shape for one motor command."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common
from pipeline.cli.rig import rig_app


@rig_app.command("shape")
def shape(
    alpha: Annotated[
        str, typer.Option("--alpha", help="Motor positions in steps, comma-separated, e.g. 300,0.")
    ],
    seed: Annotated[
        int | None,
        typer.Option(
            "--seed",
            help="Robot instance (default: the seed in rig.instance, the robot that record drives).",
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object instead of a table.")
    ] = False,
    plot: Annotated[
        Path | None,
        typer.Option("--plot", help="Also draw the shape (side and front view) to this PNG."),
    ] = None,
) -> None:
    """Solve the virtual finger's shape at motor positions ALPHA and print markers, tip and tensions."""
    from pipeline.rig.finger import load_finger

    values = _common.parse_floats(alpha, "--alpha")
    finger = load_finger(_common.params().rig, seed=seed)
    state = finger.solve(values)
    tip = state.tip_position
    if plot is not None:
        from pipeline.rig.shape_plot import plot_shapes

        plot_shapes(
            [state],
            plot,
            title=f"virtual finger, instance seed {finger.ground_truth.seed}",
            cube_side=finger.spec.cube_side,
        )
        typer.echo(f"wrote {plot}", err=True)
    if as_json:
        out = {
            "alpha": [int(a) for a in state.alpha],
            "markers": {str(m.id): [float(c) for c in m.center] for m in state.markers},
            "tip": [float(c) for c in tip],
            "tensions": [float(t) for t in state.tensions],
            "seed": finger.ground_truth.seed,
            "residual": state.residual,
            "units": {"alpha": "steps", "markers": "m", "tip": "m", "tensions": "N"},
        }
        typer.echo(json.dumps(out))
        return
    # angle between the tip tangent and straight down
    bend = math.degrees(math.acos(max(-1.0, min(1.0, -float(state.tip_rotation[2, 2])))))
    typer.echo(
        f"alpha [steps]   {', '.join(str(int(a)) for a in state.alpha)}   (robot instance seed {finger.ground_truth.seed})"
    )
    typer.echo(f"tensions [N]    {', '.join(f'{t:.3f}' for t in state.tensions)}")
    typer.echo(
        f"tip [mm]        x {1e3 * tip[0]:8.2f}   y {1e3 * tip[1]:8.2f}   z {1e3 * tip[2]:8.2f}   bend {bend:.1f} deg from -z"
    )
    typer.echo("marker   s [mm]    x [mm]    y [mm]    z [mm]")
    stations = dict(zip(finger.spec.markers.ids, finger.spec.markers.stations, strict=True))
    for m in state.markers:
        c = 1e3 * m.center
        typer.echo(f"{m.id:6d} {1e3 * stations[m.id]:8.1f} {c[0]:9.2f} {c[1]:9.2f} {c[2]:9.2f}")
    typer.echo(
        f"residual {state.residual:.1e} after {state.iterations} Newton iterations (cube frame, metres inside)"
    )
