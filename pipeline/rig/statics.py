"""Static equilibrium of a tendon-driven rod: shooting, Newton's method and a tendon active set.

The unknowns are the rod's internal force and moment at the base (body frame) and the tension
of every taut tendon. One Newton iteration integrates the nominal guess and one forward-
difference perturbation per unknown in a single batched pass (:mod:`pipeline.rig._shooting`)
and solves the square linear system. The residuals are the total load at the tip minus the
applied tip load, and, for a tendon driven by displacement, the mismatch between its tension
and its stretch times its stiffness. A tendon's stretch is the pull δ applied at the motor plus
the change of its path length; it is taut with τ = k · stretch, or slack with τ = 0 where the
stretch is negative. Slack is handled exactly with an active set: solve with the taut set fixed,
drop tendons with negative tension, add slack ones that would stretch, and repeat.

Unknowns and residuals are scaled by EI/L² (forces), EI/L (moments) and the tendon offset
(lengths). A warm start reuses the previous solution and its Jacobian: the residual depends on
the pull linearly, so a first-order predictor lands close to the new equilibrium.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import NonConvergenceError
from pipeline.rig._shooting import Shooter, Shot

__all__ = ["Drive", "StaticSolution", "solve_statics"]


@dataclass(frozen=True)
class Drive:
    """How the P tendons are loaded: fixed tensions, or pulls against their axial stiffness.

    Attributes:
        tension: Fixed tensions [N], shape (P,), or None when driven by displacement.
        pull: Length pulled in at the motor, from the taut home [m], shape (P,); negative pays out.
        stiffness: Axial stiffness of each tendon [N/m], shape (P,).
        rest_lengths: Path length of each tendon at which it is just taut [m], shape (P,).
    """

    tension: np.ndarray | None = None
    pull: np.ndarray | None = None
    stiffness: np.ndarray | None = None
    rest_lengths: np.ndarray | None = None

    def __post_init__(self) -> None:
        by_force = self.tension is not None
        by_pull = (
            self.pull is not None and self.stiffness is not None and self.rest_lengths is not None
        )
        if by_force == by_pull:
            raise ValueError("Drive needs either tension, or pull with stiffness and rest_lengths")
        for name in ("tension", "pull", "stiffness", "rest_lengths"):
            value = getattr(self, name)
            if value is not None:
                arr = np.array(value, dtype=float).reshape(-1)
                if not np.all(np.isfinite(arr)):
                    raise ValueError(f"Drive.{name} must be finite, got {value!r}")
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)
        if by_pull and not np.all(self.stiffness > 0):
            raise ValueError(f"Drive.stiffness must be positive [N/m], got {self.stiffness}")

    @property
    def by_force(self) -> bool:
        """True when the tensions are given rather than solved for."""
        return self.tension is not None


@dataclass(frozen=True)
class StaticSolution:
    """A converged equilibrium and what a warm start needs.

    Attributes:
        x: Scaled unknowns: base force/(EI/L²), base moment/(EI/L), tensions/(EI/L²), shape (6 + P,).
        active: Which tendons are taut, shape (P,).
        tensions: Tendon tensions [N], shape (P,).
        positions: Centreline at the shooter's nodes [m], shape (K, 3).
        rotations: Material frames at the nodes, shape (K, 3, 3).
        path_lengths: Tendon path lengths [m], shape (P,).
        base_load: Total force [N] and moment [N m] that the finger (rod plus tendons) exerts on
            the mount at the base, cube frame, shape (6,).
        residual: Max-norm of the scaled residual at the solution.
        iterations: Newton iterations used, all active-set rounds together.
        jacobian: Scaled Jacobian at the solution, shape (U, U), U = 6 + number of solved tensions.
        pull: The pulls this solution was solved for [m], shape (P,), or None.
    """

    x: np.ndarray
    active: np.ndarray
    tensions: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    path_lengths: np.ndarray
    base_load: np.ndarray
    residual: float
    iterations: int
    jacobian: np.ndarray
    pull: np.ndarray | None


class _Problem:
    """Residuals of one drive and one active set, evaluated for a batch of unknown vectors."""

    def __init__(self, shooter: Shooter, drive: Drive, active: np.ndarray) -> None:
        rod = shooter.rod
        self.shooter, self.drive = shooter, drive
        ei = rod.young[0] * rod.second_moment
        self.f_scale = ei / rod.length**2
        self.m_scale = ei / rod.length
        offsets = [np.linalg.norm(t.offset) for t in rod.tendons]
        self.l_scale = max([*offsets, 1e-3 * rod.length])
        p = shooter.P
        self.solved = np.zeros(p, bool) if drive.by_force else active.copy()
        self.free = np.concatenate([np.arange(6), 6 + np.flatnonzero(self.solved)])
        self.scale = np.concatenate([np.full(3, self.f_scale), np.full(3, self.m_scale)])

    def tensions(self, x: np.ndarray) -> np.ndarray:
        """Tensions [N] of a batch of unknown vectors (B, 6 + P), shape (B, P)."""
        if self.drive.by_force:
            return np.broadcast_to(self.drive.tension, (x.shape[0], self.shooter.P))
        return np.where(self.solved, x[:, 6:] * self.f_scale, 0.0)

    def evaluate(self, x: np.ndarray, keep: bool) -> tuple[np.ndarray, Shot]:
        """Scaled residuals of a batch of unknown vectors (B, 6 + P), shape (B, U)."""
        sh = self.shooter
        rod = sh.rod
        tau = self.tensions(x)
        vu0 = sh.wstar + x[:, :6] * self.scale / sh.base_k6
        shot = sh.run(vu0, tau, keep=keep)
        rot = shot.tip_rotation
        total = np.concatenate(
            [rot @ shot.tip_load[:, :3, None], rot @ shot.tip_load[:, 3:, None]], axis=1
        )[..., 0]
        applied = np.concatenate([rod.tip_force, rod.tip_moment])
        res = [(total - applied) / self.scale]
        if not self.drive.by_force:
            d = self.drive
            stretch = d.pull + shot.path_lengths - d.rest_lengths  # (B, P)
            mism = (tau / d.stiffness - stretch) / self.l_scale
            res.append(mism[:, self.solved])
        return np.concatenate(res, axis=1), shot

    def base_load(self, x: np.ndarray) -> np.ndarray:
        """Total load (rod plus tendons) across the base section, cube frame, shape (6,)."""
        sh = self.shooter
        first = sh.steps[0]
        vu0 = sh.wstar + x[None, :6] * self.scale / sh.base_k6
        body = sh.body_load(vu0, self.tensions(x[None]) * first.mask, first.k6, first.start)[0]
        rot = sh.rod.base_rotation
        return np.concatenate([rot @ body[:3], rot @ body[3:]])

    def stretch(self, shot: Shot) -> np.ndarray:
        """Stretch of every tendon in shot 0 [m], shape (P,)."""
        d = self.drive
        return d.pull + shot.path_lengths[0] - d.rest_lengths


def _newton(problem: _Problem, x0: np.ndarray, tol: float, max_iter: int, eps: float = 1e-6):
    """Damped Newton on the free unknowns; returns (x, shot, residual, iterations, jacobian)."""
    free = problem.free
    x = x0.copy()
    best: tuple[float, np.ndarray, np.ndarray] | None = None  # (norm, x, step)
    lam = 1.0
    for it in range(max_iter):
        batch = np.tile(x, (1 + free.size, 1))
        batch[1 + np.arange(free.size), free] += eps
        with np.errstate(all="ignore"):
            res, shot = problem.evaluate(batch, keep=True)
        r = res[0]
        norm = float(np.max(np.abs(r))) if r.size else 0.0
        finite = bool(np.all(np.isfinite(res)))
        if finite and norm < tol:
            return x, shot, norm, it, (res[1:] - r).T / eps
        if best is not None and (not finite or norm > 0.9 * best[0] + tol):
            lam *= 0.5  # no progress: step back towards the best point
            if lam < 1e-3:
                break
            x = best[1] + lam * best[2]
            continue
        jac = (res[1:] - r).T / eps  # (U, U)
        try:
            step = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(step)):
            break
        # cap the step so a poor guess cannot throw the rod far out of its range
        big = float(np.max(np.abs(step)))
        if big > 20.0:
            step *= 20.0 / big
        full = np.zeros_like(x)
        full[free] = step
        best, lam = (norm, x.copy(), full), 1.0
        x = x + full
    last = best[0] if best is not None else float("inf")
    raise NonConvergenceError(f"static solve did not converge (residual {last:.3g})", residual=last)


def solve_statics(
    shooter: Shooter,
    drive: Drive,
    warm: StaticSolution | None = None,
    tol: float = 1e-9,
    max_iter: int = 40,
) -> StaticSolution:
    """Solve the rod's static equilibrium under ``drive``.

    Args:
        shooter: The discretised rod.
        drive: Tendon loads.
        warm: A previous solution of the same rod to start from (and predict with).
        tol: Max-norm of the scaled residual to accept.
        max_iter: Newton iterations per active-set round.

    Raises:
        NonConvergenceError: Newton's method or the active set did not settle.
    """
    p = shooter.P
    if warm is not None:
        x, active = warm.x.copy(), warm.active.copy()
    else:
        x = np.zeros(6 + p)
        active = np.ones(p, bool) if drive.by_force else drive.pull >= 0
    if warm is not None and not drive.by_force and warm.pull is not None:
        prob = _Problem(shooter, drive, active)
        if warm.jacobian.shape == (prob.free.size, prob.free.size):
            # the residual's pull term is -pull/l_scale on each solved tendon row
            dr = np.concatenate(
                [np.zeros(6), -(drive.pull - warm.pull)[prob.solved] / prob.l_scale]
            )
            try:
                x[prob.free] -= np.linalg.solve(warm.jacobian, dr)
            except np.linalg.LinAlgError:
                pass
    iterations = 0
    seen: set[tuple[bool, ...]] = set()
    for _ in range(2 * p + 4):
        prob = _Problem(shooter, drive, active)
        x[6:][~prob.solved] = 0.0
        x, shot, norm, its, jac = _newton(prob, x, tol, max_iter)
        iterations += its
        tau = prob.tensions(x[None])[0]
        if drive.by_force:
            flip = np.zeros(p, bool)
        else:
            stretch = prob.stretch(shot)
            # flip only beyond the solve's own accuracy, so a tendon at the slack boundary settles
            flip = (active & (tau < -10 * tol * prob.f_scale)) | (
                ~active & (stretch > 10 * tol * prob.l_scale)
            )
        if not flip.any():
            return StaticSolution(
                x=x,
                active=active,
                tensions=np.array(tau)
                if drive.by_force
                else np.where(active, np.maximum(tau, 0.0), 0.0),
                positions=shot.positions,
                rotations=shot.rotations,
                path_lengths=shot.path_lengths[0],
                base_load=prob.base_load(x),
                residual=norm,
                iterations=iterations,
                jacobian=jac,
                pull=None if drive.by_force else np.array(drive.pull),
            )
        seen.add(tuple(active))
        active = active ^ flip
        if tuple(active) in seen:
            break
        if not drive.by_force:
            # a newly taut tendon starts from the tension its stretch asks for
            new = active & flip
            x[6:][new] = np.maximum(stretch[new], 0.0) * drive.stiffness[new] / prob.f_scale
    raise NonConvergenceError(
        "tendon active set did not settle (taut/slack cycling)", residual=float("nan")
    )
