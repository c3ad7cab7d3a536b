"""The reality gap: one manufactured finger, drawn from its nominal design by a seed.

A cast silicone finger is never its drawing. A seeded instance multiplies Young's modulus of
each segment by 1 + U(−a, a) (uneven curing and mixing), shifts each tendon channel by
U(−b, b) in d1 and d2 (mould tolerance), gives the stress-free finger a constant curvature
with components U(−c, c) about d1 and d2 (it warps as it cures), and tilts and shifts the mount
by a small rotation vector with components U(−θ, θ) and an offset U(−e, e) (assembly). The
pipeline never reads these values: only tests and evaluation do, through
:attr:`pipeline.rig.finger.VirtualFinger.ground_truth`. Draws come from
``numpy.random.default_rng(seed)`` in a fixed order, so a seed names one robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.config import rig_table
from pipeline.errors import ConfigError
from pipeline.rig.spec import FingerSpec

__all__ = ["RealityGap", "gap_from_params", "perturb", "rotation_vector"]


@dataclass(frozen=True)
class RealityGap:
    """Magnitudes of the manufacturing perturbations, and the seed of the default instance.

    Attributes:
        seed: Seed of the instance that ``record`` drives.
        stiffness: Relative half-range of each segment's Young's modulus (0.1 = ±10 %).
        tendon_offset: Half-range of each tendon offset component [m].
        rest_curvature: Half-range of each rest-curvature component [rad/m].
        mount_tilt: Half-range of each component of the mount's rotation vector [rad].
        mount_shift: Half-range of each component of the mount's offset [m].
    """

    seed: int
    stiffness: float
    tendon_offset: float
    rest_curvature: float
    mount_tilt: float
    mount_shift: float

    def __post_init__(self) -> None:
        for name in ("stiffness", "tendon_offset", "rest_curvature", "mount_tilt", "mount_shift"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(
                    f"[rig.instance] {name} must be a finite magnitude >= 0, got {value}"
                )
        if self.stiffness >= 1:
            raise ConfigError(
                f"[rig.instance] stiffness_spread must be < 1 (a modulus stays positive), got {self.stiffness}"
            )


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
        )
    except KeyError as e:
        raise ConfigError(f"[rig.instance] is missing {e.args[0]!r}; present: {sorted(t)}") from e
    except (TypeError, ValueError) as e:
        raise ConfigError(f"[rig.instance] holds a malformed value: {e}") from e


def rotation_vector(w: np.ndarray) -> np.ndarray:
    """Rotation matrix exp(ŵ) of a rotation vector ``w`` [rad], shape (3,) -> (3, 3) (Rodrigues)."""
    angle = float(np.linalg.norm(w))
    if angle == 0.0:
        return np.eye(3)
    k = np.asarray(w, dtype=float) / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * (kx @ kx)


def perturb(nominal: FingerSpec, gap: RealityGap, seed: int) -> FingerSpec:
    """The spec of instance ``seed`` of the nominal finger."""
    rng = np.random.default_rng(seed)
    s, p = nominal.young.size, nominal.tendon_offsets.shape[0]
    young = nominal.young * (1.0 + rng.uniform(-gap.stiffness, gap.stiffness, s))
    offsets = nominal.tendon_offsets + rng.uniform(-gap.tendon_offset, gap.tendon_offset, (p, 2))
    curvature = nominal.rest_curvature + rng.uniform(-gap.rest_curvature, gap.rest_curvature, 2)
    tilt = rotation_vector(rng.uniform(-gap.mount_tilt, gap.mount_tilt, 3))
    shift = rng.uniform(-gap.mount_shift, gap.mount_shift, 3)
    return nominal.with_(
        young=young,
        tendon_offsets=offsets,
        rest_curvature=curvature,
        mount_rotation=tilt @ nominal.mount_rotation,
        mount_position=nominal.mount_position + shift,
    )
