"""``softik solve``: IK from a bundle for one goal (a tip point or a goal file)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app


def _goal_file(path: Path) -> dict:
    """Read goal.json: {"goal": [N numbers or null]} or {"markers": {id: [x, y, z]}}, optional "weights"."""
    from pipeline.errors import BadGoalError

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as e:
        raise BadGoalError(f"{path}: no such goal file") from e
    except (OSError, ValueError) as e:
        raise BadGoalError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(data, dict) or not ("goal" in data or "markers" in data):
        raise BadGoalError(
            f'{path}: expected {{"goal": [...]}} or {{"markers": {{"ID": [x, y, z]}}}}'
        )
    return data


@app.command("solve")
def solve(
    bundle: Annotated[Path, typer.Argument(help="The IK bundle, e.g. models/ik_bundle.npz.")],
    tip: Annotated[
        str | None, typer.Option("--tip", help="Tip goal X,Y,Z in metres (the last marker).")
    ] = None,
    goal: Annotated[
        Path | None, typer.Option("--goal", help="Goal file (JSON), see softik solve --help.")
    ] = None,
    round_steps: Annotated[
        bool, typer.Option("--round", help="Round to whole steps and re-evaluate.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Solve IK for a tip point or a goal file and print α [steps] and the residual [mm].

    A goal file is {"goal": [x0, y0, z0, x1, ...]} (null to leave a coordinate out) or
    {"markers": {"ID": [x, y, z], ...}}, with optional "weights": [N numbers].
    """
    import numpy as np

    from pipeline.errors import BadGoalError
    from pipeline.runtime import IKBundle

    if (tip is None) == (goal is None):
        raise BadGoalError("give exactly one of --tip X,Y,Z or --goal goal.json")
    ik = IKBundle.load(bundle)
    if tip is not None:
        point = _common.parse_floats(tip, "--tip")
        if len(point) != 3:
            raise BadGoalError(f"--tip needs 3 numbers X,Y,Z in metres; got {tip!r}")
        result = ik.solve_tip(point, round_steps=round_steps)
    else:
        data = _goal_file(goal)
        weights = data.get("weights")
        if "markers" in data:
            ids = [int(k) for k in data["markers"]]
            result = ik.solve(
                list(data["markers"].values()), weights, markers=ids, round_steps=round_steps
            )
        else:
            g = np.array([np.nan if v is None else v for v in data["goal"]], dtype=float)
            result = ik.solve(g, weights, round_steps=round_steps)
    ids = [int(m) for m in ik.marker_ids]
    if as_json:
        out = {
            "alpha": result.alpha.tolist(),
            "objective": result.objective,
            "region": result.region,
            "status": result.status.value,
            "rounded": result.rounded,
            "residual_mm": {
                str(m): (None if np.isnan(r) else float(r))
                for m, r in zip(ids, result.residual_mm, strict=True)
            },
        }
        typer.echo(json.dumps(out))
        return
    typer.echo(f"alpha [steps]: {', '.join(f'{a:.3f}' for a in result.alpha)}")
    shown = [
        f"{m}: {r:.3f}" for m, r in zip(ids, result.residual_mm, strict=True) if not np.isnan(r)
    ]
    typer.echo(f"residual [mm]: {', '.join(shown)}")
    typer.echo(f"region {result.region}, status {result.status.value}")
