"""The reality gap: one manufactured finger, drawn from its nominal design by a seed.

A cast silicone finger is never its drawing. A seeded instance multiplies Young's modulus of
each segment by 1 + U(−a, a) (uneven curing and mixing), shifts each tendon channel by
U(−b, b) in d1 and d2 (mould tolerance), gives the stress-free finger a constant curvature
with components U(−c, c) about d1 and d2 (it warps as it cures), and tilts and shifts the mount
by a small rotation vector with components U(−θ, θ) and an offset U(−e, e) (assembly). Each
tendon also starts with an unknown slack U(0, l) of pull (however it was tied), drawn from its
own stream so the other draws do not depend on it: at power-on a motor sits that many steps
below its taut point, which homing (:mod:`pipeline.record.homing`) finds. The pipeline never
reads these values: only tests and evaluation do, through
:attr:`pipeline.rig.finger.VirtualFinger.ground_truth`. Draws come from
``numpy.random.default_rng(seed)`` in a fixed order, so a seed names one robot. The magnitudes
come from ``[rig.instance]``, read by :func:`pipeline.config.rig.gap_from_params`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import ConfigError
from pipeline.rig.spec import FingerSpec

__all__ = ["RealityGap", "perturb", "rotation_vector", "taut_steps"]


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
        slack: Largest initial slack of each tendon at power-on [m] (drawn U(0, slack)).
    """

    seed: int
    stiffness: float
    tendon_offset: float
    rest_curvature: float
    mount_tilt: float
    mount_shift: float
    slack: float = 0.0

    def __post_init__(self) -> None:
        names = (
            "stiffness",
            "tendon_offset",
            "rest_curvature",
            "mount_tilt",
            "mount_shift",
            "slack",
        )
        for name in names:
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(
                    f"[rig.instance] {name} must be a finite magnitude >= 0, got {value}"
                )
        if self.stiffness >= 1:
            raise ConfigError(
                f"[rig.instance] stiffness_spread must be < 1 (a modulus stays positive), got {self.stiffness}"
            )


def rotation_vector(w: np.ndarray) -> np.ndarray:
    """Rotation matrix exp(ŵ) of a rotation vector ``w`` [rad], shape (3,) -> (3, 3) (Rodrigues)."""
    angle = float(np.linalg.norm(w))
    if angle == 0.0:
        return np.eye(3)
    k = np.asarray(w, dtype=float) / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * (kx @ kx)


def taut_steps(nominal: FingerSpec, gap: RealityGap, seed: int) -> np.ndarray:
    """Where each tendon of instance ``seed`` turns taut, in the board's power-on steps, shape (P,).

    The initial slack U(0, ``gap.slack``) per tendon, in whole motor steps (rounded): at
    power-on the motors stand at 0, this many steps below the points homing looks for.
    """
    rng = np.random.default_rng([seed, 0x51AC])  # own stream: the other draws do not move
    slack = rng.uniform(0.0, gap.slack, nominal.motors.count)  # (P,) [m]
    return np.rint(slack / nominal.motors.metres_per_step).astype(np.int64)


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
