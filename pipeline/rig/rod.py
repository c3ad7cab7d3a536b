"""A tendon-driven Cosserat rod: the physical description that the static solver reads.

The rod follows Rucker and Webster, "Statics and Dynamics of Continuum Robots With General
Tendon Routing and External Loading", IEEE T-RO 27(6), 2011. Its centreline p(s) and material
frame R(s) = [d1 d2 d3] are functions of the arc length s of the undeformed rod, s ∈ [0, L].
The strains are v = Rᵀp' (shear, extension; v* = e3 at rest) and u with R' = R û (bending,
torsion; u* is the rest curvature). The law is linear: the rod's internal force and moment in
the body frame are K_se (v − v*) and K_bt (u − u*), with K_se = diag(GA, GA, EA) and
K_bt = diag(EI, EI, GJ) for a solid circular section of radius ρ (A = πρ², I = πρ⁴/4, J = 2I).

The rod is split into equal segments of piecewise-constant E and G (a cast finger is not
uniform). It carries its own weight ρ_m A g per unit length, an optional dead load at the tip,
and P frictionless tendons. Tendon i runs at the offset r_i(s) in the (d1, d2) plane, turning
about d3 at a constant rate (0: straight; otherwise a helix), and is anchored at s = end_i.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["TendonRoute", "RodModel"]


def _vec(value: object, n: int, name: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class TendonRoute:
    """Where one tendon runs through the rod's cross-sections.

    Attributes:
        offset: Offset from the centreline at s = 0, in (d1, d2) [m], shape (2,).
        end: Arc length where the tendon is anchored to the rod [m].
        twist: Rate at which the offset turns about d3 [rad/m]; 0 is a straight tendon.
    """

    offset: np.ndarray
    end: float
    twist: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", _vec(self.offset, 2, "TendonRoute.offset"))
        if not self.end > 0:
            raise ValueError(f"TendonRoute.end must be a positive arc length [m], got {self.end}")
        if not np.isfinite(self.twist):
            raise ValueError(f"TendonRoute.twist must be finite [rad/m], got {self.twist}")

    def geometry(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offset r(s) and its first two arc-length derivatives, body frame, each shape (3,)."""
        c, sn = np.cos(self.twist * s), np.sin(self.twist * s)
        ox, oy = self.offset
        r = np.array([c * ox - sn * oy, sn * ox + c * oy, 0.0])
        rd = self.twist * np.array([-r[1], r[0], 0.0])
        return r, rd, -(self.twist**2) * r


@dataclass(frozen=True)
class RodModel:
    """A Cosserat rod with tendons, loads and a fixed base.

    Attributes:
        length: Undeformed length L [m].
        radius: Radius ρ of the solid circular cross-section [m].
        young: Young's modulus E of each of S equal segments, base first [Pa], shape (S,).
        shear: Shear modulus G of each segment [Pa], shape (S,).
        density: Mass density [kg/m³]; 0 for a weightless rod.
        gravity: Gravitational acceleration, cube frame [m/s²], shape (3,).
        base_position: Position of the clamped base, cube frame [m], shape (3,).
        base_rotation: Material frame at the base, columns (d1, d2, d3), shape (3, 3).
        tendons: The tendon routes (P of them).
        rest_curvature: Constant rest curvature u* (body frame) [rad/m], shape (3,).
        tip_force: Dead force on the tip, cube frame [N], shape (3,).
        tip_moment: Dead moment on the tip, cube frame [N m], shape (3,).
    """

    length: float
    radius: float
    young: np.ndarray
    shear: np.ndarray
    density: float
    gravity: np.ndarray
    base_position: np.ndarray
    base_rotation: np.ndarray
    tendons: tuple[TendonRoute, ...]
    rest_curvature: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_moment: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if not (self.length > 0 and self.radius > 0):
            raise ValueError(
                f"RodModel length and radius must be positive [m], got {self.length}, {self.radius}"
            )
        young = np.array(self.young, dtype=float).reshape(-1)
        shear = np.array(self.shear, dtype=float).reshape(-1)
        if (
            young.size == 0
            or young.shape != shear.shape
            or not (np.all(young > 0) and np.all(shear > 0))
        ):
            raise ValueError(
                f"RodModel young and shear must be positive, one per segment; got {young}, {shear}"
            )
        young.setflags(write=False)
        shear.setflags(write=False)
        object.__setattr__(self, "young", young)
        object.__setattr__(self, "shear", shear)
        if not self.density >= 0:
            raise ValueError(f"RodModel.density must be >= 0 [kg/m³], got {self.density}")
        for name in ("gravity", "base_position", "rest_curvature", "tip_force", "tip_moment"):
            object.__setattr__(self, name, _vec(getattr(self, name), 3, f"RodModel.{name}"))
        rot = np.array(self.base_rotation, dtype=float)
        if (
            rot.shape != (3, 3)
            or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-9)
            or np.linalg.det(rot) < 0
        ):
            raise ValueError(
                f"RodModel.base_rotation must be a proper rotation matrix, got {rot.tolist()}"
            )
        rot.setflags(write=False)
        object.__setattr__(self, "base_rotation", rot)
        object.__setattr__(self, "tendons", tuple(self.tendons))
        for i, t in enumerate(self.tendons):
            if t.end > self.length + 1e-12:
                raise ValueError(
                    f"tendon {i} ends at s = {t.end} m, beyond the rod's length {self.length} m"
                )

    @property
    def area(self) -> float:
        """Cross-section area A [m²]."""
        return float(np.pi * self.radius**2)

    @property
    def second_moment(self) -> float:
        """Second moment of area I about d1 or d2 [m⁴]."""
        return float(np.pi * self.radius**4 / 4)

    @property
    def segments(self) -> int:
        """Number S of constant-stiffness segments."""
        return int(self.young.size)

    def segment_bounds(self) -> np.ndarray:
        """Arc lengths of the segment boundaries, 0 and L included [m], shape (S + 1,)."""
        return np.linspace(0.0, self.length, self.segments + 1)

    def stiffness(self, segment: int) -> np.ndarray:
        """Diagonal of (K_se, K_bt) of one segment: (GA, GA, EA, EI, EI, GJ), shape (6,)."""
        e, g = self.young[segment], self.shear[segment]
        a, i = self.area, self.second_moment
        return np.array([g * a, g * a, e * a, e * i, e * i, 2 * g * i])

    def weight_per_length(self) -> np.ndarray:
        """Distributed self-weight ρ_m A g, cube frame [N/m], shape (3,)."""
        return self.density * self.area * self.gravity

    def rest_path_lengths(self, samples: int = 2001) -> np.ndarray:
        """Length of each tendon's path in the stress-free rod (v = v*, u = u*) [m], shape (P,)."""
        out = np.zeros(len(self.tendons))
        for i, t in enumerate(self.tendons):
            s = np.linspace(0.0, t.end, samples)
            ang = t.twist * s
            r = np.stack(
                [
                    np.cos(ang) * t.offset[0] - np.sin(ang) * t.offset[1],
                    np.sin(ang) * t.offset[0] + np.cos(ang) * t.offset[1],
                    np.zeros(samples),
                ],
                axis=1,
            )
            rd = t.twist * np.stack([-r[:, 1], r[:, 0], np.zeros(samples)], axis=1)
            tangent = (
                np.array([0.0, 0.0, 1.0]) + np.cross(self.rest_curvature, r) + rd
            )  # (samples, 3)
            speed = np.linalg.norm(tangent, axis=1)
            out[i] = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(s)))
        return out
