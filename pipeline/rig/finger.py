"""The virtual finger: motor positions in, static shape out.

:class:`VirtualFinger` couples the stepper motors (:mod:`pipeline.rig.motors`) to the tendon-driven
Cosserat rod (:mod:`pipeline.rig.statics`): a command α [steps] pulls tendon i in by δ_i, the
tendon's tension is its stiffness times its stretch (0 when slack), and tension and shape are
solved together. Results depend on α alone, never on the order of calls: every solve starts
from a cached equilibrium on a coarse lattice of motor positions (``anchor_spacing`` steps
apart), and each lattice point is reached by a fixed path from α = 0. Sweeps therefore stay
cheap (warm starts) and byte-identical whatever order or process solves them.

Assumptions: quasi-static (no dynamics, no hysteresis), frictionless tendons, linear
elasticity at the strains a silicone finger sees, no contact with the cube walls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config.rig import RigConfig
from pipeline.errors import ConfigError, NonConvergenceError
from pipeline.rig._shooting import Shooter
from pipeline.rig.instance import RealityGap, perturb, taut_steps
from pipeline.rig.markers import marker_poses
from pipeline.rig.spec import FingerSpec, SolverSettings
from pipeline.rig.state import FingerState
from pipeline.rig.statics import Drive, StaticSolution, solve_statics

__all__ = ["GroundTruth", "VirtualFinger", "load_finger"]


@dataclass(frozen=True)
class GroundTruth:
    """What the simulated robot really is. For tests and evaluation only, never for fitting.

    Attributes:
        seed: Seed of the instance, or None for the nominal robot.
        nominal: The robot as designed.
        actual: The robot as simulated (nominal plus the reality gap).
        gap: The perturbation magnitudes the instance was drawn with.
        taut: Where each tendon turns taut, in the board's power-on steps, shape (P,): the
            initial slack homing must find (``()`` for none). The simulator's α counts from
            these points (α = 0: every tendon just taut).
    """

    seed: int | None
    nominal: FingerSpec
    actual: FingerSpec
    gap: RealityGap | None
    taut: tuple[int, ...] = ()

    def taut_steps(self) -> np.ndarray:
        """:attr:`taut` as an int64 array, shape (P,) (zeros when there is no slack)."""
        return np.array(self.taut or (0,) * self.actual.motors.count, dtype=np.int64)


def _orthonormal(rotations: np.ndarray) -> np.ndarray:
    """Nearest rotations (polar factor) of nearly orthonormal matrices, shape (K, 3, 3)."""
    u, _, vt = np.linalg.svd(rotations)
    return u @ vt


class VirtualFinger:
    """A tendon-driven silicone finger hanging in the learning cube.

    Args:
        spec: The robot to simulate.
        solver: Discretisation and tolerances.
        truth: Ground truth to expose (defaults to ``spec`` as both nominal and actual).
        home: Where the commands' 0 is, in steps from the taut points [steps], shape (P,):
            a robot homed a few steps off its taut points (as image-based homing leaves it)
            takes command α at the simulator's α + ``home``. Default 0 (homed exactly).
    """

    def __init__(
        self,
        spec: FingerSpec,
        solver: SolverSettings | None = None,
        truth: GroundTruth | None = None,
        home: object = None,
    ):
        self.spec = spec
        p = spec.motors.count
        self.home = np.zeros(p) if home is None else np.asarray(home, dtype=float).reshape(p)
        if np.any(self.home != np.rint(self.home)):
            raise ConfigError(
                f"a finger's home offset must be whole steps, got {self.home.tolist()}"
            )
        self.solver = solver or SolverSettings()
        self._truth = truth or GroundTruth(seed=None, nominal=spec, actual=spec, gap=None)
        self.motors = spec.motors
        rod = spec.rod()
        self._shooter = Shooter(rod, self.solver.steps, spec.markers.stations)
        self._rest = rod.rest_path_lengths()
        self._anchors: dict[tuple[int, ...], StaticSolution] = {}

    @property
    def ground_truth(self) -> GroundTruth:
        """The robot's real parameters (tests and evaluation only)."""
        return self._truth

    @property
    def stations(self) -> np.ndarray:
        """Arc lengths of the nodes a :class:`FingerState` reports [m], shape (K,)."""
        return self._shooter.nodes.copy()

    def _drive(self, alpha: np.ndarray) -> Drive:
        return Drive(
            pull=self.motors.pull(alpha),
            stiffness=self.spec.tendon_stiffness,
            rest_lengths=self._rest,
        )

    def _solve_path(
        self, start: StaticSolution | None, a: np.ndarray, b: np.ndarray, depth: int = 0
    ) -> StaticSolution:
        """Solve at ``b`` from the solution ``start`` at ``a``, halving the step on failure."""
        s = self.solver
        try:
            return solve_statics(
                self._shooter, self._drive(b), start, tol=s.tol, max_iter=s.max_iter
            )
        except NonConvergenceError as e:
            if depth >= 8 or np.max(np.abs(b - a)) <= 1:
                msg = (
                    f"finger shape at alpha = {b.astype(int).tolist()} steps: {e}; "
                    "try more [rig.solver] steps or a larger max_iter"
                )
                raise NonConvergenceError(msg, alpha=b.copy(), residual=e.residual) from e
        mid = np.round(0.5 * (a + b))
        first = self._solve_path(start, a, mid, depth + 1)
        return self._solve_path(first, mid, b, depth + 1)

    def _anchor(self, key: tuple[int, ...]) -> StaticSolution:
        """The cached solution at lattice point ``key`` (multiples of anchor_spacing)."""
        if key in self._anchors:
            return self._anchors[key]
        step = self.solver.anchor_spacing
        target = np.array(key, dtype=float) * step
        if not any(key):
            sol = self._solve_path(None, target, target)
        else:
            # parent: one lattice step towards the origin on the largest component (first on ties)
            i = int(np.argmax(np.abs(key)))
            parent = list(key)
            parent[i] -= int(np.sign(key[i]))
            start = self._anchor(tuple(parent))
            sol = self._solve_path(start, np.array(parent, dtype=float) * step, target)
        self._anchors[key] = sol
        return sol

    def _lattice_key(self, alpha: np.ndarray) -> tuple[int, ...]:
        step = self.solver.anchor_spacing
        lo = np.ceil(np.array(self.motors.min_steps) / step)
        hi = np.floor(np.array(self.motors.max_steps) / step)
        return tuple(int(k) for k in np.clip(np.round(alpha / step), lo, hi))

    def solve(self, alpha: object) -> FingerState:
        """The static shape of the finger at motor positions ``alpha``.

        Args:
            alpha: Motor positions [steps], shape (P,); whole steps within the motor limits.

        Raises:
            ConfigError: Wrong number of positions, or not whole steps.
            MotorLimitError: A position outside the motor limits.
            NonConvergenceError: The static problem did not converge (carries alpha and residual).
        """
        steps = self.motors.check(alpha).astype(float)
        return self._state(steps, self._equilibrium(steps + self.home))

    def mount_load(self, alpha: object) -> np.ndarray:
        """Force [N] and moment [N m] the finger exerts on its mount at ``alpha``, cube frame, shape (6,).

        Args:
            alpha: Motor positions [steps], shape (P,).
        """
        steps = self.motors.check(alpha).astype(float) + self.home
        return self._equilibrium(steps).base_load.copy()

    def _equilibrium(self, steps: np.ndarray) -> StaticSolution:
        """The static solution at valid motor positions, started from its lattice anchor."""
        key = self._lattice_key(steps)
        anchor = self._anchor(key)
        base = np.array(key, dtype=float) * self.solver.anchor_spacing
        return anchor if np.array_equal(base, steps) else self._solve_path(anchor, base, steps)

    def _state(self, alpha: np.ndarray, sol: StaticSolution) -> FingerState:
        spec = self.spec
        s = self._shooter.nodes
        rotations = _orthonormal(sol.rotations)
        markers = marker_poses(spec.markers, s, sol.positions, rotations, spec.radius)
        return FingerState(
            alpha=alpha,
            s=s,
            positions=sol.positions,
            rotations=rotations,
            radius=np.full(s.shape, spec.radius),
            markers=markers,
            tensions=sol.tensions,
            residual=sol.residual,
            iterations=sol.iterations,
        )


def load_finger(
    rig: RigConfig,
    seed: int | None = None,
    nominal: bool = False,
    home: object = None,
) -> VirtualFinger:
    """The virtual finger of the robot ``rig`` describes (``Params.rig``: the ``[rig.*]`` tables).

    Args:
        rig: The robot as designed, its reality gap and the simulator's settings.
        seed: Robot instance; None picks ``[rig.instance] seed`` (the robot ``record`` drives).
        nominal: Simulate the nominal design, without the reality gap (tests and evaluation).
        home: Where homing put each motor's 0, in the board's power-on steps, shape (P,) (a
            recording's homing offsets); the finger then takes commands counted from there.
            None: homed exactly at the instance's taut points.
    """
    spec, gap, solver = rig.spec, rig.gap, rig.solver
    if nominal:
        truth = GroundTruth(seed=None, nominal=spec, actual=spec, gap=None)
        return VirtualFinger(spec, solver, truth, home)
    chosen = gap.seed if seed is None else int(seed)
    actual = perturb(spec, gap, chosen)
    taut = taut_steps(spec, gap, chosen)
    truth = GroundTruth(
        seed=chosen, nominal=spec, actual=actual, gap=gap, taut=tuple(int(v) for v in taut)
    )
    offset = None if home is None else np.asarray(home, dtype=float).reshape(-1) - taut
    return VirtualFinger(actual, solver, truth, offset)
