"""Batched shooting for the tendon-driven Cosserat rod: integrate many initial guesses at once.

The state along s is y = (p, R, v, u, ℓ): position, frame (row-major), shear/extension and
curvature strains, and the length of every tendon's path so far. Between nodes it follows the
ODE of Rucker and Webster (IEEE T-RO 2011, eqs. 13-15): with tendon tangents p_i^b' = v +
u × r_i + ṙ_i in the body frame and A_i = τ_i (I − h_i h_iᵀ)/|p_i^b'|, the strain rates solve

    (K + Σ_i L_i A_i L_iᵀ) [v'; u'] = [−û n − Rᵀf; −û m − v̂ n] − Σ_i L_i A_i (û(p_i^b' + ṙ_i) + r̈_i),

where L_i = [I; r̂_i], n = K_se(v − v*), m = K_bt(u − u*) and f is the self-weight per length.
At a node where the stiffness changes or a tendon ends, the strains jump so that the total
load carried by rod and tendons, N = R(n + Σ τ_i h_i) and M = R(m + Σ τ_i r_i × h_i), stays
continuous; this also gives the point load of a terminating tendon and the kink forces of
the tendons that go on. The jump is solved by Newton's method on that algebraic equation.

All B shots of one pass (the nominal guess and its finite-difference perturbations) go through
one call: :meth:`Shooter.run` hands them to the compiled kernel (:mod:`pipeline.rig._kernel`);
:meth:`Shooter.run_numpy` is the readable reference, the same fixed-step RK4 loop on one
(B, 18 + P) numpy array, which tests compare with the kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.rig.rod import RodModel

__all__ = ["Shooter", "Shot"]

_E3 = np.array([0.0, 0.0, 1.0])


def _hat(a: np.ndarray) -> np.ndarray:
    """Skew matrix â with â b = a × b, shape (3, 3)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


# (v, u) @ _HAT2 -> flattened (v̂, û), shape (6, 18)
_HAT2 = np.zeros((6, 18))
for _k in range(3):
    _HAT2[_k, :9] = _hat(np.eye(3)[_k]).ravel()
    _HAT2[3 + _k, 9:] = _hat(np.eye(3)[_k]).ravel()


@dataclass(frozen=True)
class _Cross:
    """Tendon geometry at one arc length, in the shapes the batched ODE needs (P tendons)."""

    pb: np.ndarray  # (6, 3P): (v, u) @ pb gives every v + u × r_i
    lt: np.ndarray  # (P, 3, 6): L_iᵀ
    llt: np.ndarray  # (P, 36): L_i L_iᵀ, flattened
    rd: np.ndarray | None  # (3P,) ṙ_i, None when all tendons are straight
    rdd: np.ndarray | None  # (P, 3) r̈_i


@dataclass(frozen=True)
class _Step:
    """One RK4 step from node k to node k + 1."""

    h: float
    k6: np.ndarray  # (6,) stiffness diagonal of the segment
    mask: np.ndarray  # (P,) 1 where the tendon runs through this step
    start: _Cross
    mid: _Cross
    end: _Cross
    junction: bool  # the strains jump at the step's first node


@dataclass(frozen=True)
class Shot:
    """The end of a batch of shots.

    Attributes:
        tip_load: Total load at the tip, body frame, (n + Σ τ h, m + Σ τ r × h), shape (B, 6).
        tip_rotation: Material frame at the tip, shape (B, 3, 3).
        path_lengths: Length of every tendon's path [m], shape (B, P).
        positions: Centreline at the nodes of shot 0 [m], shape (K, 3), when kept.
        rotations: Material frames at the nodes of shot 0, shape (K, 3, 3), when kept.
    """

    tip_load: np.ndarray
    tip_rotation: np.ndarray
    path_lengths: np.ndarray
    positions: np.ndarray | None
    rotations: np.ndarray | None


class Shooter:
    """The rod discretised for shooting: nodes, per-step constants, and the batched integrator."""

    def __init__(self, rod: RodModel, steps: int, stations: tuple[float, ...] = ()) -> None:
        """Discretise ``rod`` into about ``steps`` RK4 steps with nodes at every breakpoint.

        Args:
            rod: The rod.
            steps: Number of uniform RK4 steps before breakpoints are added.
            stations: Extra arc lengths that must be nodes (marker stations) [m].
        """
        if steps < 2:
            raise ValueError(f"steps must be >= 2, got {steps}")
        self.rod = rod
        length = rod.length
        bounds = rod.segment_bounds()
        breaks = {0.0, length, *bounds.tolist(), *(t.end for t in rod.tendons), *stations}
        breaks = sorted(b for b in breaks if 0.0 <= b <= length)
        merged = [breaks[0]]
        for b in breaks[1:]:
            if b - merged[-1] > 1e-9 * length:
                merged.append(b)
        nodes = [0.0]
        h0 = length / steps
        for a, b in zip(merged[:-1], merged[1:], strict=True):
            n = max(1, int(np.ceil((b - a) / h0 - 1e-6)))
            nodes.extend(np.linspace(a, b, n + 1)[1:].tolist())
        self.nodes = np.array(nodes)
        self.P = len(rod.tendons)
        self.weight = rod.weight_per_length()
        self._crosses: dict[float, _Cross] = {}
        self._straight = all(t.twist == 0.0 for t in rod.tendons)
        steps_: list[_Step] = []
        prev: tuple[int, tuple[float, ...]] | None = None
        for a, b in zip(self.nodes[:-1], self.nodes[1:], strict=True):
            mid = 0.5 * (a + b)
            seg = min(int(np.searchsorted(bounds, mid) - 1), rod.segments - 1)
            mask = np.array([1.0 if t.end > mid else 0.0 for t in rod.tendons])
            key = (seg, tuple(mask))
            steps_.append(
                _Step(
                    h=float(b - a),
                    k6=rod.stiffness(seg),
                    mask=mask,
                    start=self._cross(a),
                    mid=self._cross(mid),
                    end=self._cross(b),
                    junction=prev is not None and key != prev,
                )
            )
            prev = key
        self.steps = tuple(steps_)
        self.wstar = np.concatenate([_E3, rod.rest_curvature])  # (6,) rest strains (v*, u*)
        self.base_k6 = self.steps[0].k6
        self._tables = self._kernel_tables()

    def _kernel_tables(self) -> dict[str, np.ndarray]:
        """The per-step tables of :func:`pipeline.rig._kernel.shoot`."""
        p, steps = self.P, self.steps
        geo = np.zeros((len(steps), 3, 3, p, 3))
        for k, (a, b) in enumerate(zip(self.nodes[:-1], self.nodes[1:], strict=True)):
            for j, s in enumerate((a, 0.5 * (a + b), b)):
                for i, t in enumerate(self.rod.tendons):
                    geo[k, j, :, i] = t.geometry(s)
        return {
            "hs": np.array([st.h for st in steps]),
            "k6s": np.stack([st.k6 for st in steps]),
            "masks": np.stack([st.mask for st in steps]) if p else np.zeros((len(steps), 0)),
            "junction": np.array([st.junction for st in steps]),
            "geo": geo,
        }

    def _cross(self, s: float) -> _Cross:
        key = 0.0 if self._straight else float(s)
        if key in self._crosses:
            return self._crosses[key]
        p = self.P
        geo = [t.geometry(s) for t in self.rod.tendons]
        ls = np.zeros((p, 6, 3))
        for i, (r, _, _) in enumerate(geo):
            ls[i, :3] = np.eye(3)
            ls[i, 3:] = _hat(r)
        lt = ls.transpose(0, 2, 1).copy()
        pb = ls.transpose(1, 0, 2).reshape(6, 3 * p).copy()
        llt = (ls @ lt).reshape(p, 36)
        rd = rdd = None
        if not self._straight:
            rd = np.concatenate([g[1] for g in geo]) if p else np.zeros(0)
            rdd = np.stack([g[2] for g in geo]) if p else np.zeros((0, 3))
        cross = _Cross(pb=pb, lt=lt, llt=llt, rd=rd, rdd=rdd)
        self._crosses[key] = cross
        return cross

    def _tendons(self, vu: np.ndarray, tau: np.ndarray, c: _Cross):
        """Tendon tangents and their load terms for strains ``vu`` (B, 6) and tensions (B, P)."""
        b = vu.shape[0]
        pb = vu @ c.pb
        if c.rd is not None:
            pb = pb + c.rd
        pb = pb.reshape(b, self.P, 3)
        nrm = np.sqrt(np.einsum("bpi,bpi->bp", pb, pb))  # (B, P)
        h = pb / nrm[..., None]
        lh = (h[:, :, None, :] @ c.lt)[:, :, 0, :]  # (B, P, 6) L_i h_i
        cc = tau / nrm  # (B, P)
        return pb, nrm, h, lh, cc

    def _matrix(self, k6: np.ndarray, c: _Cross, lh: np.ndarray, cc: np.ndarray) -> np.ndarray:
        """K + Σ L_i A_i L_iᵀ, shape (B, 6, 6)."""
        b = lh.shape[0]
        lhc = lh * cc[..., None]
        return np.diag(k6) + (cc @ c.llt).reshape(b, 6, 6) - lhc.transpose(0, 2, 1) @ lh

    def _rhs(
        self, y: np.ndarray, tau: np.ndarray, k6: np.ndarray, mask: np.ndarray, c: _Cross
    ) -> np.ndarray:
        b = y.shape[0]
        vu = y[:, 12:18]
        rot = y[:, 3:12].reshape(b, 3, 3)
        hats = (vu @ _HAT2).reshape(b, 2, 3, 3)
        vh, uh = hats[:, 0], hats[:, 1]
        pb, nrm, h, lh, cc = self._tendons(vu, tau, c)
        mat = self._matrix(k6, c, lh, cc)
        nm = (vu - self.wstar) * k6  # (B, 6): n, m in the body frame
        t = uh @ nm.reshape(b, 2, 3).transpose(0, 2, 1)  # (B, 3, 2): û n, û m
        rhs = np.empty((b, 6))
        rhs[:, :3] = -t[:, :, 0] - self.weight @ rot
        rhs[:, 3:] = -t[:, :, 1] - (vh @ nm[:, :3, None])[:, :, 0]
        q = pb if c.rd is None else pb + c.rd.reshape(self.P, 3)
        w = -(q @ uh)  # (B, P, 3): û (p_i^b' + ṙ_i)
        if c.rdd is not None:
            w = w + c.rdd
        wperp = w - h * np.einsum("bpi,bpi->bp", h, w)[..., None]
        rhs -= (wperp * cc[..., None]).reshape(b, 3 * self.P) @ c.pb.T
        dvu = np.linalg.solve(mat, rhs[..., None])[..., 0]
        dy = np.empty_like(y)
        dy[:, :3] = (rot @ vu[:, :3, None])[:, :, 0]
        dy[:, 3:12] = (rot @ uh).reshape(b, 9)
        dy[:, 12:18] = dvu
        dy[:, 18:] = nrm * mask
        return dy

    def body_load(self, vu: np.ndarray, tau: np.ndarray, k6: np.ndarray, c: _Cross) -> np.ndarray:
        """Total load (n + Σ τ h, m + Σ τ r × h) in the body frame, shape (B, 6); tau is masked."""
        _, _, _, lh, _ = self._tendons(vu, tau, c)
        return (vu - self.wstar) * k6 + np.einsum("bp,bpi->bi", tau, lh)

    def _junction(
        self, vu: np.ndarray, tau: np.ndarray, before: _Step, after: _Step, c: _Cross
    ) -> np.ndarray:
        """Strains just after a node so that the total load is continuous across it."""
        target = self.body_load(vu, tau * before.mask, before.k6, c)
        tau_a = tau * after.mask
        # rod-only guess, then Newton with the tendon terms
        x = (
            self.wstar
            + (target - np.einsum("bp,bpi->bi", tau_a, self._tendons(vu, tau_a, c)[3])) / after.k6
        )
        for _ in range(8):
            _, _, _, lh, cc = self._tendons(x, tau_a, c)
            g = (x - self.wstar) * after.k6 + np.einsum("bp,bpi->bi", tau_a, lh) - target
            dx = np.linalg.solve(self._matrix(after.k6, c, lh, cc), g[..., None])[..., 0]
            x = x - dx
            if np.max(np.abs(dx)) < 1e-14:
                break
        return x

    def run(self, vu0: np.ndarray, tau: np.ndarray, keep: bool = False) -> Shot:
        """Integrate B shots from the base to the tip with the compiled kernel.

        Args:
            vu0: Strains (v, u) at the base, shape (B, 6).
            tau: Tendon tensions [N], shape (B, P).
            keep: Also return the centreline and frames of shot 0 at every node.
        """
        from pipeline.rig._kernel import shoot

        rod, tb = self.rod, self._tables
        b = vu0.shape[0]
        traj = np.empty((len(self.steps) + 1, 12))
        tip, rot, paths = np.empty((b, 6)), np.empty((b, 9)), np.empty((b, self.P))
        shoot(
            np.array(vu0, dtype=float, order="C"),  # fresh writable copies: one compiled signature
            np.array(tau, dtype=float, order="C"),
            rod.base_position,
            np.ascontiguousarray(rod.base_rotation).ravel(),
            self.wstar,
            self.weight,
            tb["hs"],
            tb["k6s"],
            tb["masks"],
            tb["junction"],
            tb["geo"],
            traj,
            tip,
            rot,
            paths,
        )
        return Shot(
            tip_load=tip,
            tip_rotation=rot.reshape(b, 3, 3),
            path_lengths=paths,
            positions=traj[:, :3] if keep else None,
            rotations=traj[:, 3:].reshape(-1, 3, 3) if keep else None,
        )

    def run_numpy(self, vu0: np.ndarray, tau: np.ndarray, keep: bool = False) -> Shot:
        """The same integration as :meth:`run`, vectorised over shots in numpy (the reference).

        Args:
            vu0: Strains (v, u) at the base, shape (B, 6).
            tau: Tendon tensions [N], shape (B, P).
            keep: Also return the centreline and frames of shot 0 at every node.
        """
        rod = self.rod
        b = vu0.shape[0]
        y = np.zeros((b, 18 + self.P))
        y[:, :3] = rod.base_position
        y[:, 3:12] = rod.base_rotation.ravel()
        y[:, 12:18] = vu0
        kept = [y[0, :12].copy()] if keep else None
        prev: _Step | None = None
        for st in self.steps:
            if st.junction and prev is not None:
                y[:, 12:18] = self._junction(y[:, 12:18], tau, prev, st, st.start)
            tm = tau * st.mask
            hh = st.h
            k1 = self._rhs(y, tm, st.k6, st.mask, st.start)
            k2 = self._rhs(y + (0.5 * hh) * k1, tm, st.k6, st.mask, st.mid)
            k3 = self._rhs(y + (0.5 * hh) * k2, tm, st.k6, st.mask, st.mid)
            k4 = self._rhs(y + hh * k3, tm, st.k6, st.mask, st.end)
            y = y + (hh / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            if kept is not None:
                kept.append(y[0, :12].copy())
            prev = st
        last = self.steps[-1]
        tip = self.body_load(y[:, 12:18], tau * last.mask, last.k6, last.end)
        positions = rotations = None
        if kept is not None:
            arr = np.array(kept)
            positions, rotations = arr[:, :3], arr[:, 3:12].reshape(-1, 3, 3)
        return Shot(
            tip_load=tip,
            tip_rotation=y[:, 3:12].reshape(b, 3, 3),
            path_lengths=y[:, 18:].copy(),
            positions=positions,
            rotations=rotations,
        )
