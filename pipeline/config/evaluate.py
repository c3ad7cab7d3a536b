"""``[evaluate]``: how the closed-loop evaluation draws targets and searches, parsed once.

Held-out targets are motor commands drawn uniformly (whole steps, within the motor limits) with
their own seed, so they are independent of the sampling plan the model was fitted on; the
oracle's settings bound its search on the simulator (see :mod:`pipeline.evaluate.oracle`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from pipeline.config.keys import default
from pipeline.config.tables import from_table
from pipeline.errors import ConfigError

if TYPE_CHECKING:
    from pipeline.config.params import Params
    from pipeline.evaluate.gap import GapConfig

__all__ = [
    "INSTANCE_SPREADS",
    "EvaluateConfig",
    "evaluate_config",
    "gap_config",
    "gap_instance",
    "scaled_instance",
]

INSTANCE_SPREADS = (
    "stiffness_spread",
    "offset_spread",
    "rest_curvature",
    "mount_tilt_deg",
    "mount_shift",
)
"""The ``[rig.instance]`` half-ranges a gap scale multiplies (seed, segments and slack stay)."""


@dataclass(frozen=True)
class EvaluateConfig:
    """Closed-loop evaluation settings.

    Attributes:
        targets: Number of held-out targets T.
        seed: Seed of the targets' motor commands.
        global_order: Order of the global polynomial model compared with the bundle.
        oracle_step: Finite-difference step of the oracle's Jacobian [steps], >= 1.
        oracle_iterations: Gauss-Newton iterations of the oracle before its integer polish.
        oracle_polish: Rounds of the oracle's ±1-step neighbour search at most.
        model_grid: Levels per motor of the nominal-simulator grid the model-based (digital
            twin) IK starts from.
        model_starts: Nearest grid points the model-based IK searches from; it then runs the
            oracle's search with the oracle's settings, on the nominal simulator.
    """

    targets: int = default("evaluate", "targets")
    seed: int = default("evaluate", "seed")
    global_order: int = default("evaluate", "global_order")
    oracle_step: int = default("evaluate", "oracle_step")
    oracle_iterations: int = default("evaluate", "oracle_iterations")
    oracle_polish: int = default("evaluate", "oracle_polish")
    model_grid: int = default("evaluate", "model_grid")
    model_starts: int = default("evaluate", "model_starts")

    def __post_init__(self) -> None:
        if self.targets < 1:
            raise ConfigError(f"[evaluate] targets must be >= 1; got {self.targets}")
        if not 1 <= self.global_order <= 8:
            raise ConfigError(f"[evaluate] global_order must be 1..8; got {self.global_order}")
        if self.oracle_step < 1 or self.oracle_iterations < 0 or self.oracle_polish < 0:
            raise ConfigError(
                "[evaluate] oracle_step must be >= 1 and oracle_iterations, oracle_polish >= 0; "
                f"got {self.oracle_step}, {self.oracle_iterations}, {self.oracle_polish}"
            )

        if self.model_grid < 2 or self.model_starts < 1:
            raise ConfigError(
                "[evaluate] model_grid must be >= 2 and model_starts >= 1; "
                f"got {self.model_grid}, {self.model_starts}"
            )

    def to_json(self) -> dict[str, Any]:
        """The settings as JSON-ready values."""
        return asdict(self)


def evaluate_config(table: dict[str, Any], **overrides: Any) -> EvaluateConfig:
    """An :class:`EvaluateConfig` from the ``[evaluate]`` table, with command-line overrides.

    Raises:
        ConfigError: Unknown keys or bad values.
    """
    own = {k: v for k, v in table.items() if k != "gap"}  # [evaluate.gap]: gap_config
    return from_table(EvaluateConfig, own, "evaluate", **overrides)


def gap_config(table: dict[str, Any]) -> GapConfig:
    """A :class:`~pipeline.evaluate.gap.GapConfig` from the ``[evaluate.gap]`` table.

    Raises:
        ConfigError: Unknown keys or bad values.
    """
    from pipeline.evaluate.gap import GapConfig  # the sweep's module imports this one

    return from_table(GapConfig, table, "evaluate.gap")


def gap_instance(params: Params) -> dict[str, Any]:
    """What the reality-gap report records of the unscaled ``[rig.instance]``: its seed, the
    :data:`INSTANCE_SPREADS` half-ranges and the slack, as given (declared defaults for
    absent keys).

    Raises:
        ConfigError: A bad ``[rig.*]`` table (a required key of ``[rig.instance]`` missing, ...).
    """
    params.rig  # noqa: B018  (parsed and checked first: a missing required key is one line)
    table = params.table("rig.instance")
    keys = ("seed", *INSTANCE_SPREADS, "slack")
    return {k: table[k] if k in table else default("rig.instance", k) for k in keys}


def scaled_instance(params: Params, scale: float, cfg: GapConfig) -> Params:
    """The parameters of one gap scale: every :data:`INSTANCE_SPREADS` half-range of
    ``[rig.instance]`` times ``scale``, the sweep's plan (``[record] grid``, ``random``) and
    ``[evaluate] targets``, and no ``[evaluate.gap]``. Every table a stage records is that of
    the new object, so each scale's artifacts record the instance they were made for.

    Raises:
        ConfigError: A bad ``[rig.*]`` table (as :func:`gap_instance`).
    """
    from pipeline.config.params import Params

    given = gap_instance(params)  # checked first: a bad [rig.*] table is one line
    tables = params.tables()
    instance = tables.setdefault("rig", {}).setdefault("instance", {})
    for key in INSTANCE_SPREADS:
        instance[key] = float(given[key]) * scale
    tables["record"] = {**tables.get("record", {}), "grid": cfg.grid, "random": cfg.random}
    tables["evaluate"] = {k: v for k, v in tables.get("evaluate", {}).items() if k != "gap"}
    tables["evaluate"]["targets"] = cfg.targets
    return Params.of(tables, params.source)
