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
) -> None:
    """Write the self-contained IK bundle a controller loads ([export] in params.toml)."""
    from pipeline.config import section
    from pipeline.export import export_bundle

    p = _common.params()
    result = export_bundle(model, out, section(p, "export"), p.get("fit", {}))
    what = f"{result.partition}, {result.regions} regions, order {result.order}, {result.size_bytes / 1024:.1f} KiB"
    _common.echo_outcome(out, result.up_to_date, what, f"wrote {out}: {what}")
