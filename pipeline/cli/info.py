"""``softik params``: show the parameters a stage will use."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from pipeline.cli import _common, app
from pipeline.config import params_hash, shown_table


@app.command("params")
def show_params(
    table: Annotated[
        str | None, typer.Argument(help="A table such as rig.finger; all tables when omitted.")
    ] = None,
) -> None:
    """Print the parameters (as JSON) and their hash, as a stage would record them."""
    chosen = shown_table(_common.params().tables(), table)
    typer.echo(json.dumps(chosen, indent=2, sort_keys=True))
    typer.echo(f"sha256: {params_hash(chosen)}", err=True)
