"""``softik demo ...``: demonstrations on the virtual rig (``softik demo strike``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app

__all__ = ["demo_app"]

demo_app = typer.Typer(
    help="Demonstrations on the virtual rig.", no_args_is_help=True, rich_markup_mode=None
)
app.add_typer(demo_app, name="demo")


@demo_app.command("strike")
def strike(
    bundle: Annotated[Path, typer.Option("--bundle", help="IK bundle.")] = Path(
        "models/ik_bundle.npz"
    ),
    balls: Annotated[int, typer.Option("--balls", help="Number of balls to strike.")] = 1,
    out: Annotated[Path, typer.Option("--out", help="MCAP episode to write.")] = Path(
        "reports/default/strike.mcap"
    ),
    seed: Annotated[int | None, typer.Option("--seed", help="Override [demo.strike] seed.")] = None,
    quiet: _common.Quiet = False,
) -> None:
    """See a ball with the cameras, solve tip IK toward it, drive the motors, report the miss."""
    from pipeline.demo.strike import run_strikes

    run = run_strikes(bundle, out, _common.params(), balls, seed=seed, quiet=quiet)
    if len(run.strikes) <= 10:
        for s in run.strikes:
            typer.echo(
                f"ball {s.ball}: at {_mm(s.center)} mm, seen {s.detection_error_mm:.2f} mm off, "
                f"alpha {[int(v) for v in s.alpha]}, miss {s.miss_mm:.2f} mm -> {'hit' if s.hit else 'miss'}"
            )
    m = run.summary()
    typer.echo(
        f"{m['hits']}/{m['balls']} hits ({100 * m['success_rate']:.0f} %, hit = tip within {run.hit_mm:g} mm of the "
        f"ball's surface); miss median {m['miss_median_mm']:.2f} mm, max {m['miss_max_mm']:.2f} mm; "
        f"detection error median {m['detection_median_mm']:.2f} mm"
    )
    typer.echo(f"wrote {run.out}")


def _mm(p: object) -> str:
    import numpy as np

    return "(" + ", ".join(f"{1e3 * v:.1f}" for v in np.asarray(p)) + ")"
