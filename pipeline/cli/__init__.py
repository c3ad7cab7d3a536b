"""The ``softik`` command line: thin Typer commands over the library.

Each command parses its arguments, calls the library and prints the result. A
:class:`~pipeline.errors.SoftIKError` becomes one line on stderr and exit code 1; a usage
error exits with code 2 (Click's convention). Library code never imports Typer. Command
modules import their heavy dependencies inside the command, so ``softik --help`` is fast.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import Annotated

import typer

from pipeline import __version__
from pipeline.cli import _common
from pipeline.errors import SoftIKError

__all__ = ["app", "main", "run"]


def _usage_error_types() -> tuple[type[Exception], ...]:
    """Click's UsageError, from the copy Typer vendors (Typer >= 0.20) and from Click itself."""
    found: list[type[Exception]] = []
    for module in ("typer._click.exceptions", "click.exceptions"):
        try:
            found.append(importlib.import_module(module).UsageError)
        except (ImportError, AttributeError):
            continue
    return tuple(found)


_USAGE_ERRORS = _usage_error_types()

app = typer.Typer(
    name="softik",
    help="Data-driven inverse kinematics for soft robots, from learning-cube recordings to an IK bundle.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Help texts name params tables and units in brackets ([export], [steps]): print them as
    # written, not as Rich markup.
    rich_markup_mode=None,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"softik {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    params: Annotated[
        Path | None,
        typer.Option("--params", help="Parameter file (default: $SOFTIK_PARAMS or ./params.toml)."),
    ] = None,
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """softik: record, extract, fit, validate and export soft-robot IK models."""
    _common.set_params_path(params)


def _register() -> None:
    """Attach every command module to the app (each adds its commands or sub-app)."""
    from pipeline.cli import commands  # noqa: F401  (registers on import)


def run(argv: list[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default: ``sys.argv[1:]``) and return the exit code."""
    _register()
    try:
        rv = app(args=argv, prog_name="softik", standalone_mode=False)
    except SoftIKError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except _USAGE_ERRORS as e:
        e.show()
        return 2
    except (typer.Abort, KeyboardInterrupt):
        print("interrupted", file=sys.stderr)
        return 130
    return rv if isinstance(rv, int) else 0


def main() -> None:
    """Entry point of the ``softik`` console script."""
    sys.exit(run())
