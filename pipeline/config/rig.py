"""``[rig.*]``: the robot as designed and the simulator's settings, parsed once.

:func:`spec_from_params` reads the nominal finger (``[rig.cube]``, ``[rig.finger]``,
``[rig.tendons]``, ``[rig.motors]``, ``[rig.markers]``, ``[rig.instance]``) into a
:class:`~pipeline.rig.spec.FingerSpec`, :func:`gap_from_params` the reality gap of
``[rig.instance]`` into a :class:`~pipeline.rig.instance.RealityGap`, :func:`solver_from_params`
the discretisation into a :class:`~pipeline.rig.spec.SolverSettings`. Every read goes through
:func:`~pipeline.config.tables.rig_table`, which checks the whole rig description; the motor
limits come from :func:`~pipeline.config.board.motor_limits`, the one reader of
``[rig.motors] min_steps`` and ``max_steps`` (the board's limits are the same numbers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.config.board import motor_limits
from pipeline.config.keys import default
from pipeline.config.tables import rig_table
from pipeline.errors import ConfigError
from pipeline.rig.instance import RealityGap
from pipeline.rig.markers import MarkerLayout
from pipeline.rig.motors import MotorSpec
from pipeline.rig.spec import FingerSpec, SolverSettings, mount_frame

__all__ = ["RigConfig", "gap_from_params", "rig_config", "solver_from_params", "spec_from_params"]


@dataclass(frozen=True, eq=False)
class RigConfig:
    """The robot of ``[rig.*]``: what the simulator (:func:`pipeline.rig.finger.load_finger`)
    is built from.

    Attributes:
        spec: The nominal finger, as designed.
        gap: How an instance differs from it (``[rig.instance]``).
        solver: The simulator's discretisation (``[rig.solver]``).
    """

    spec: FingerSpec
    gap: RealityGap
    solver: SolverSettings


def rig_config(params: dict[str, Any]) -> RigConfig:
    """The :class:`RigConfig` of the ``[rig.*]`` tables.

    Raises:
        ConfigError: A table or key is missing or unknown, or a value is out of range.
    """
    return RigConfig(spec_from_params(params), gap_from_params(params), solver_from_params(params))


def _get(table: dict[str, Any], key: str, where: str) -> Any:
    if key not in table:
        raise ConfigError(f"[{where}] is missing {key!r}; present: {sorted(table)}")
    return table[key]


def spec_from_params(params: dict[str, Any]) -> FingerSpec:
    """The nominal finger from the ``[rig.cube]``, ``[rig.finger]``, ``[rig.tendons]``,
    ``[rig.motors]``, ``[rig.markers]`` and ``[rig.instance]`` tables.

    Raises:
        ConfigError: A table or key is missing or unknown, or a value is out of range.
    """
    cube, fin = rig_table(params, "cube"), rig_table(params, "finger")
    ten, mot = rig_table(params, "tendons"), rig_table(params, "motors")
    min_steps, max_steps = motor_limits(params)
    mk, inst = rig_table(params, "markers"), rig_table(params, "instance")
    try:
        motors = MotorSpec(
            steps_per_rev=int(_get(mot, "steps_per_rev", "rig.motors")),
            microsteps=int(_get(mot, "microsteps", "rig.motors")),
            pulley_radius=float(_get(mot, "pulley_radius", "rig.motors")),
            min_steps=tuple(min_steps),
            max_steps=tuple(max_steps),
        )
        markers = MarkerLayout(
            dictionary=str(mk.get("dictionary", default("rig.markers", "dictionary"))),
            ids=tuple(_get(mk, "ids", "rig.markers")),
            stations=tuple(_get(mk, "stations", "rig.markers")),
            size=float(_get(mk, "size", "rig.markers")),
            standoff=float(_get(mk, "standoff", "rig.markers")),
            faces=tuple(mk.get("faces", default("rig.markers", "faces"))),
        )
        segments = int(_get(inst, "stiffness_segments", "rig.instance"))
        if segments < 1:
            raise ConfigError(f"[rig.instance] stiffness_segments must be >= 1, got {segments}")
        return FingerSpec(
            length=float(_get(fin, "length", "rig.finger")),
            radius=0.5 * float(_get(fin, "diameter", "rig.finger")),
            young=np.full(segments, float(_get(fin, "young", "rig.finger"))),
            poisson=float(_get(fin, "poisson", "rig.finger")),
            density=float(_get(fin, "density", "rig.finger")),
            gravity=float(_get(fin, "gravity", "rig.finger")),
            mount_position=np.array(_get(fin, "mount_position", "rig.finger"), dtype=float),
            mount_rotation=mount_frame(
                _get(fin, "mount_d3", "rig.finger"), _get(fin, "mount_d1", "rig.finger")
            ),
            tendon_offsets=np.array(_get(ten, "offsets", "rig.tendons"), dtype=float),
            tendon_ends=np.array(_get(ten, "ends", "rig.tendons"), dtype=float),
            tendon_twist=np.array(_get(ten, "twist", "rig.tendons"), dtype=float),
            tendon_stiffness=np.array(_get(ten, "stiffness", "rig.tendons"), dtype=float),
            motors=motors,
            markers=markers,
            cube_side=float(_get(cube, "side", "rig.cube")),
        )
    except (TypeError, ValueError) as e:
        raise ConfigError(f"[rig.*] tables hold a malformed value: {e}") from e


def gap_from_params(params: dict[str, Any]) -> RealityGap:
    """The reality gap from ``[rig.instance]``.

    Raises:
        ConfigError: The table is missing, has an unknown key, or lacks or mangles a value.
    """
    t = rig_table(params, "instance")
    try:
        return RealityGap(
            seed=int(t["seed"]),
            stiffness=float(t["stiffness_spread"]),
            tendon_offset=float(t["offset_spread"]),
            rest_curvature=float(t["rest_curvature"]),
            mount_tilt=np.deg2rad(float(t["mount_tilt_deg"])),
            mount_shift=float(t["mount_shift"]),
            slack=float(t.get("slack", default("rig.instance", "slack"))),
        )
    except KeyError as e:
        raise ConfigError(f"[rig.instance] is missing {e.args[0]!r}; present: {sorted(t)}") from e
    except (TypeError, ValueError) as e:
        raise ConfigError(f"[rig.instance] holds a malformed value: {e}") from e


def solver_from_params(params: dict[str, Any]) -> SolverSettings:
    """Solver settings from ``[rig.solver]``.

    Raises:
        ConfigError: The table is missing, has an unknown key or a malformed value.
    """
    sol = rig_table(params, "solver")
    try:
        return SolverSettings(
            steps=int(sol.get("steps", default("rig.solver", "steps"))),
            tol=float(sol.get("tol", default("rig.solver", "tol"))),
            max_iter=int(sol.get("max_iter", default("rig.solver", "max_iter"))),
            anchor_spacing=int(sol.get("anchor_spacing", default("rig.solver", "anchor_spacing"))),
        )
    except (TypeError, ValueError) as e:
        raise ConfigError(f"[rig.solver] holds a malformed value: {e}") from e
