"""Helpers shared by the CLI command modules: the params file, options several commands
take, argument parsing, and the line a stage prints when it is done."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from pipeline.config.params import Params, load
from pipeline.errors import ConfigError

__all__ = [
    "Quiet",
    "RigSeed",
    "echo_outcome",
    "params",
    "params_path",
    "parse_floats",
    "parse_ints",
    "scheduler_option",
    "set_params_path",
]

Quiet = Annotated[bool, typer.Option("--quiet", help="No progress bar.")]
"""``--quiet``: the option of every command that shows a progress bar."""

RigSeed = Annotated[
    int | None,
    typer.Option("--seed", help="Rig instance: robot perturbation and sensor noise."),
]
"""``--seed``: which instance of the virtual rig (robot and camera noise) to use."""

_params_path: Path | None = None


def set_params_path(path: Path | None) -> None:
    """Remember the ``--params`` option of the root command."""
    global _params_path
    _params_path = path


def params_path() -> Path | None:
    """The ``--params`` path given on the command line, if any."""
    return _params_path


def params() -> Params:
    """The params file chosen by ``--params``, ``$SOFTIK_PARAMS`` or ``./params.toml``, read
    and checked once: the object the command hands to the stage it runs."""
    return load(_params_path)


def scheduler_option(work: str = "") -> Any:
    """The ``--scheduler`` option of a command that can run its ``work`` (e.g. ``"the folds"``)
    on a Dask cluster."""
    run = f"Run {work} " if work else "Run "
    return typer.Option(
        "--scheduler",
        help=f"{run}on the Dask cluster at tcp://HOST:PORT (default: [compute] scheduler; '' = local).",
    )


def echo_outcome(out: object, up_to_date: bool, detail: str, wrote: str) -> None:
    """Print ``OUT is up to date (DETAIL)`` when the stage found nothing to do, else ``wrote``."""
    typer.echo(f"{out} is up to date ({detail})" if up_to_date else wrote)


def parse_floats(text: str, what: str) -> list[float]:
    """Parse ``"1,2.5,3"`` into floats, or raise a ConfigError naming ``what``."""
    try:
        values = [float(v) for v in text.split(",") if v.strip() != ""]
    except ValueError as e:
        raise ConfigError(
            f"{what} must be comma-separated numbers, like 300,0; got {text!r}"
        ) from e
    if not values:
        raise ConfigError(f"{what} must hold at least one number, like 300,0; got {text!r}")
    return values


def parse_ints(text: str, what: str) -> list[int]:
    """Parse ``"1,3,5"`` or ranges ``"1-5"`` into ints, or raise a ConfigError naming ``what``."""
    out: list[int] = []
    try:
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            if "-" in part[1:]:
                lo, hi = part.split("-", 1)
                out.extend(range(int(lo), int(hi) + 1))
            else:
                out.append(int(part))
    except ValueError as e:
        raise ConfigError(
            f"{what} must be integers or ranges, like 1-5 or 1,3,9; got {text!r}"
        ) from e
    if not out:
        raise ConfigError(f"{what} must hold at least one integer; got {text!r}")
    return out
