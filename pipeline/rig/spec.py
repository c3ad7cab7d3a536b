"""The physical description of the virtual finger, read from the ``[rig.*]`` tables of params.toml.

A :class:`FingerSpec` is everything that decides the robot's shape: body, material, mount,
tendons, motors and markers. The nominal spec is what a designer drew; the reality gap
(:mod:`pipeline.rig.instance`) turns it into the spec of one manufactured instance. Shear
modulus follows from Young's modulus and Poisson's ratio, G = E / (2(1 + ν)) (silicone is nearly
incompressible, ν ≈ 0.5, G ≈ E/3). The mount frame is given by its tangent d3 and its d1 axis in
the cube frame; d2 = d3 × d1.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pipeline.config.keys import default
from pipeline.errors import ConfigError
from pipeline.rig.markers import MarkerLayout
from pipeline.rig.motors import MotorSpec
from pipeline.rig.rod import RodModel, TendonRoute

__all__ = ["FingerSpec", "SolverSettings", "mount_frame"]


def mount_frame(d3: object, d1: object) -> np.ndarray:
    """Rotation with columns (d1, d2 = d3 × d1, d3) from two cube-frame directions, shape (3, 3).

    Raises:
        ConfigError: The directions are not unit-length-able or not perpendicular.
    """
    a3, a1 = np.asarray(d3, dtype=float), np.asarray(d1, dtype=float)
    if a3.shape != (3,) or a1.shape != (3,) or np.linalg.norm(a3) == 0 or np.linalg.norm(a1) == 0:
        raise ConfigError(
            f"[rig.finger] mount_d3 and mount_d1 must be nonzero 3-vectors; got {d3!r}, {d1!r}"
        )
    a3, a1 = a3 / np.linalg.norm(a3), a1 / np.linalg.norm(a1)
    if abs(a3 @ a1) > 1e-6:
        raise ConfigError(
            f"[rig.finger] mount_d3 {list(d3)} and mount_d1 {list(d1)} must be perpendicular"
        )
    return np.stack([a1, np.cross(a3, a1), a3], axis=1)


@dataclass(frozen=True)
class FingerSpec:
    """One tendon-driven finger in its cube.

    Attributes:
        length: Finger length L [m].
        radius: Radius of the circular cross-section [m].
        young: Young's modulus of each equal segment, base first [Pa], shape (S,).
        poisson: Poisson's ratio ν of the silicone.
        density: Density of the silicone [kg/m³].
        gravity: Magnitude of gravity, acting along −z [m/s²].
        mount_position: Base of the finger, cube frame [m], shape (3,).
        mount_rotation: Material frame at the base, columns (d1, d2, d3), shape (3, 3).
        rest_curvature: Curvature of the stress-free finger about (d1, d2) [rad/m], shape (2,).
        tendon_offsets: Offsets of the P tendons in (d1, d2) at the base [m], shape (P, 2).
        tendon_ends: Arc length where each tendon is anchored [m], shape (P,).
        tendon_twist: Helix rate of each tendon's offset about d3 [rad/m], shape (P,).
        tendon_stiffness: Axial stiffness of each tendon, motor to anchor [N/m], shape (P,).
        motors: The tendon motors.
        markers: The markers on the finger.
        cube_side: Inner side of the cube [m].
    """

    length: float
    radius: float
    young: np.ndarray
    poisson: float
    density: float
    gravity: float
    mount_position: np.ndarray
    mount_rotation: np.ndarray
    tendon_offsets: np.ndarray
    tendon_ends: np.ndarray
    tendon_twist: np.ndarray
    tendon_stiffness: np.ndarray
    motors: MotorSpec
    markers: MarkerLayout
    cube_side: float
    rest_curvature: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self) -> None:
        shapes = {
            "young": (-1,),
            "mount_position": (3,),
            "mount_rotation": (3, 3),
            "tendon_offsets": (-1, 2),
            "tendon_ends": (-1,),
            "tendon_twist": (-1,),
            "tendon_stiffness": (-1,),
            "rest_curvature": (2,),
        }
        for name, shape in shapes.items():
            arr = np.array(getattr(self, name), dtype=float)
            try:
                arr = arr.reshape(shape)
            except ValueError as e:
                raise ConfigError(f"finger {name} must have shape {shape}, got {arr.shape}") from e
            if not np.all(np.isfinite(arr)):
                raise ConfigError(f"finger {name} must be finite, got {arr.tolist()}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        p = self.tendon_offsets.shape[0]
        if not (
            self.tendon_ends.size
            == self.tendon_twist.size
            == self.tendon_stiffness.size
            == p
            == self.motors.count
        ):
            raise ConfigError(
                f"[rig.tendons] needs one offset, end, twist and stiffness per motor ({self.motors.count} motors); "
                f"got {p} offsets, {self.tendon_ends.size} ends, {self.tendon_twist.size} twists, "
                f"{self.tendon_stiffness.size} stiffnesses"
            )
        if not (
            self.length > 0 and self.radius > 0 and np.all(self.young > 0) and self.density >= 0
        ):
            raise ConfigError(
                "[rig.finger] length, diameter and young must be positive and density >= 0"
            )
        if not -1.0 < self.poisson <= 0.5:
            raise ConfigError(f"[rig.finger] poisson must lie in (-1, 0.5], got {self.poisson}")
        if np.any(np.linalg.norm(self.tendon_offsets, axis=1) >= self.radius):
            raise ConfigError(
                f"[rig.tendons] offsets must lie inside the finger (radius {self.radius} m)"
            )
        if np.any(self.tendon_ends <= 0) or np.any(self.tendon_ends > self.length + 1e-12):
            raise ConfigError(
                f"[rig.tendons] ends must lie in (0, length = {self.length}] m, got {self.tendon_ends}"
            )
        if np.any(self.tendon_stiffness <= 0):
            raise ConfigError(
                f"[rig.tendons] stiffness must be positive [N/m], got {self.tendon_stiffness}"
            )
        if any(not 0 <= s <= self.length for s in self.markers.stations):
            raise ConfigError(
                f"[rig.markers] stations must lie on the finger, in [0, {self.length}] m"
            )
        half = 0.5 * self.cube_side
        slack = 0.01  # the reality gap may shift a ceiling mount a little
        if (
            np.any(np.abs(self.mount_position[:2]) > half)
            or not 0 <= self.mount_position[2] <= self.cube_side + slack
        ):
            raise ConfigError(
                f"[rig.finger] mount_position {self.mount_position.tolist()} lies outside the cube"
            )

    @property
    def shear(self) -> np.ndarray:
        """Shear modulus G = E / (2(1 + ν)) of each segment [Pa], shape (S,)."""
        return self.young / (2.0 * (1.0 + self.poisson))

    def rod(self) -> RodModel:
        """The Cosserat rod of this finger (loads from gravity only)."""
        tendons = tuple(
            TendonRoute(offset=o, end=float(e), twist=float(t))
            for o, e, t in zip(
                self.tendon_offsets, self.tendon_ends, self.tendon_twist, strict=True
            )
        )
        return RodModel(
            length=self.length,
            radius=self.radius,
            young=self.young,
            shear=self.shear,
            density=self.density,
            gravity=np.array([0.0, 0.0, -self.gravity]),
            base_position=self.mount_position,
            base_rotation=self.mount_rotation,
            tendons=tendons,
            rest_curvature=np.array([*self.rest_curvature, 0.0]),
        )

    def with_(self, **changes: Any) -> FingerSpec:
        """A copy with some fields replaced."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The spec as plain JSON-able values (SI units)."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                out[name] = value.tolist()
            elif isinstance(value, MotorSpec | MarkerLayout):
                out[name] = {
                    k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(value).items()
                }
            else:
                out[name] = value
        return out


@dataclass(frozen=True)
class SolverSettings:
    """Discretisation and tolerances of the static solver.

    Attributes:
        steps: Uniform RK4 steps along the finger (nodes at breakpoints are added).
        tol: Max-norm of the scaled boundary residual to accept.
        max_iter: Newton iterations per active-set round.
        anchor_spacing: Spacing of the cached warm-start lattice in motor space [steps].
    """

    steps: int = default("rig.solver", "steps")
    tol: float = default("rig.solver", "tol")
    max_iter: int = default("rig.solver", "max_iter")
    anchor_spacing: int = default("rig.solver", "anchor_spacing")

    def __post_init__(self) -> None:
        if self.steps < 4 or not self.tol > 0 or self.max_iter < 1 or self.anchor_spacing < 1:
            raise ConfigError(
                f"[rig.solver] needs steps >= 4, tol > 0, max_iter >= 1, anchor_spacing >= 1; got {self}"
            )
