"""``softik solve``: IK from a bundle for one goal (a tip point or a goal file)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app

_GOAL_FORMAT = '{"goal": [x0, y0, z0, x1, ...]} or {"markers": {"ID": [x, y, z]}}'


def _numbers(values: object, what: str, path: Path, nulls: bool = False) -> list[float]:
    """``values`` as a list of floats (None kept as NaN when ``nulls``), or a BadGoalError."""
    from pipeline.errors import BadGoalError

    ok = isinstance(values, list) and all(
        (v is None and nulls) or (isinstance(v, int | float) and not isinstance(v, bool))
        for v in values
    )
    if not ok:
        allowed = "numbers or null" if nulls else "numbers"
        raise BadGoalError(f"{path}: {what} must be a list of {allowed}; got {values!r:.60}")
    return [float("nan") if v is None else float(v) for v in values]  # type: ignore[arg-type]


def _goal_file(path: Path) -> tuple[list[float] | list[list[float]], list[int] | None, object]:
    """Read and type-check goal.json.

    Returns:
        The goal (N numbers, NaN for null) or the marker points (K lists of 3), the marker ids
        (None for a full goal) and the weights (None or N numbers).

    Raises:
        BadGoalError: The file is missing, not JSON, or not of the documented shape.
    """
    from pipeline.errors import BadGoalError

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as e:
        raise BadGoalError(f"{path}: no such goal file") from e
    except (OSError, ValueError) as e:
        raise BadGoalError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(data, dict) or not ("goal" in data or "markers" in data):
        raise BadGoalError(f"{path}: expected {_GOAL_FORMAT}")
    weights = data.get("weights")
    if weights is not None:
        weights = _numbers(weights, '"weights"', path)
    if "goal" in data:
        return _numbers(data["goal"], '"goal"', path, nulls=True), None, weights
    markers = data["markers"]
    if not isinstance(markers, dict) or not markers:
        raise BadGoalError(
            f'{path}: "markers" must map marker ids to [x, y, z]; expected {_GOAL_FORMAT}'
        )
    ids, points = [], []
    for key, point in markers.items():
        try:
            ids.append(int(key))
        except ValueError:
            raise BadGoalError(
                f"{path}: marker id {key!r} is not an integer; expected {_GOAL_FORMAT}"
            ) from None
        xyz = _numbers(point, f"marker {key}", path)
        if len(xyz) != 3:
            raise BadGoalError(
                f"{path}: marker {key} needs 3 coordinates [x, y, z] in metres; got {len(xyz)}"
            )
        points.append(xyz)
    return points, ids, weights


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
        points, ids, weights = _goal_file(goal)
        result = ik.solve(np.array(points), weights, markers=ids, round_steps=round_steps)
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
