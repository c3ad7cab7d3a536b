"""``softik rig ...``: look at the learning cube directly (robot state, camera snapshots).

This module owns the ``rig`` command group. Each rig command lives in its own module that
adds itself to :data:`rig_app`.
"""

from __future__ import annotations

import typer

from pipeline.cli import app

__all__ = ["rig_app"]

rig_app = typer.Typer(
    help="Inspect the learning cube: the robot's state and the cameras' view.",
    no_args_is_help=True,
    rich_markup_mode=None,
)
app.add_typer(rig_app, name="rig")
