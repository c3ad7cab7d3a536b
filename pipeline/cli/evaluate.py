"""``softik evaluate``: closed-loop IK accuracy of a bundle on the virtual rig → a report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app


@app.command("evaluate")
def evaluate(
    bundle: Annotated[Path, typer.Argument(help="IK bundle, e.g. models/ik_bundle.npz.")] = Path(
        "models/ik_bundle.npz"
    ),
    out: Annotated[Path, typer.Option("--out", help="Report folder.")] = Path("reports/default"),
    table: Annotated[
        Path | None,
        typer.Option(
            "--table", help="The bundle's shape table (default: the one it names, in data/shapes)."
        ),
    ] = None,
    targets: Annotated[
        int | None, typer.Option("--targets", help="Override [evaluate] targets.")
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Override [evaluate] seed.")] = None,
    quiet: _common.Quiet = False,
) -> None:
    """Solve held-out targets with the bundle, a global model, the nominal simulator and an oracle; drive the simulator."""
    from pipeline.evaluate import evaluate as run

    result = run(
        bundle, out, _common.params(), table_path=table, targets=targets, seed=seed, quiet=quiet
    )
    _common.echo_outcome(
        result.report,
        result.up_to_date,
        f"{result.targets} targets",
        f"wrote {result.report} and closed_loop.png, closed_loop.json: {result.targets} targets",
    )
    typer.echo(
        f"{'[mm]':<44} {'shape mean':>10} {'median':>8} {'p95':>8} {'tip mean':>9} {'p95':>8}"
    )
    for m in result.methods.values():
        s, t = m["shape_mm"], m["tip_mm"]
        typer.echo(
            f"{m['label']:<44} {s['mean']:>10.3f} {s['median']:>8.3f} {s['p95']:>8.3f} {t['mean']:>9.3f} {t['p95']:>8.3f}"
        )
