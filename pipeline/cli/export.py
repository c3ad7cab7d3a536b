"""``softik export``: the chosen model → one IK bundle (``models/ik_bundle.npz``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app


@app.command("export")
def export(
    model: Annotated[
        Path,
        typer.Option(
            "--model",
            help="models/selected.json (from validate) or a models/NAME.model.npz (from fit).",
        ),
    ] = Path("models/selected.json"),
    out: Annotated[Path, typer.Option("--out", help="Bundle to write.")] = Path(
        "models/ik_bundle.npz"
    ),
    c_dir: Annotated[
        Path | None,
        typer.Option(
            "--c",
            help="Also write the bundle's C solver (softik_ik.h, softik_ik.c) into this folder "
            "(first-order grid or tree bundles).",
        ),
    ] = None,
) -> None:
    """Write the self-contained IK bundle a controller loads ([export] in params.toml)."""
    from pipeline.export import export_bundle
    from pipeline.runtime.ccode.write import write_c_solver

    p = _common.params()
    result = export_bundle(model, out, p.export, p.fit)
    what = f"{result.partition}, {result.regions} regions, order {result.order}, {result.size_bytes / 1024:.1f} KiB"
    _common.echo_outcome(out, result.up_to_date, what, f"wrote {out}: {what}")
    if c_dir is not None:
        c = write_c_solver(out, c_dir)
        what = (
            f"C solver, P = {c.source.n_motors}, N = {c.source.n_shape}, R = {c.source.n_regions}"
        )
        _common.echo_outcome(c_dir, c.up_to_date, what, f"wrote {c_dir}/softik_ik.h and .c: {what}")
