"""The ``softik`` command line: thin Typer commands over the library.

Each command parses its arguments, calls the library and prints the result. A
:class:`~pipeline.errors.SoftIKError` becomes one line on stderr and exit code 1; a usage
error exits with code 2 (Click's convention). Library code never imports Typer. Command
modules import their heavy dependencies inside the command, so ``softik --help`` is fast.
"""

from __future__ import annotations

import functools
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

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


class _Interrupted(Exception):
    """Ctrl-C inside a command; the message says what was kept (Typer would swallow it)."""


def _interruptible(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn``, with Ctrl-C turned into :class:`_Interrupted` carrying the stage's message."""
    if getattr(fn, "__softik_interruptible__", False):
        return fn

    @functools.wraps(fn)
    def command(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except KeyboardInterrupt as e:
            raise _Interrupted(str(e)) from e

    command.__softik_interruptible__ = True  # type: ignore[attr-defined]
    return command


def _wrap_commands(typer_app: typer.Typer) -> None:
    for info in typer_app.registered_commands:
        if info.callback is not None:
            info.callback = _interruptible(info.callback)
    for group in typer_app.registered_groups:
        if group.typer_instance is not None:
            _wrap_commands(group.typer_instance)


def _register() -> None:
    """Attach every command module to the app (each adds its commands or sub-app)."""
    from pipeline.cli import commands  # noqa: F401  (registers on import)

    _wrap_commands(app)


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
    except (typer.Abort, KeyboardInterrupt, _Interrupted) as e:
        kept = str(e) or (
            "every output is either the complete new one or the one before; run the same command again"
        )
        print(f"interrupted: {kept}", file=sys.stderr)
        return 130
    except OSError as e:  # one that no stage mapped to its own error
        where = f" ({e.filename})" if e.filename else ""
        print(
            f"error: {e.strerror or e}{where}; outputs are written atomically, so each is the "
            "complete new one or the one before; fix the cause and run again",
            file=sys.stderr,
        )
        return 1
    return rv if isinstance(rv, int) else 0


def main() -> None:
    """Entry point of the ``softik`` console script."""
    sys.exit(run())
