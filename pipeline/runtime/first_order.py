"""The exact first-order IK solver over box regions, vectorised over regions and goals.

For every region r the model is s(α) = J_r α + c_r on the box lo_r ≤ α ≤ hi_r, and IK is

    min_α ½ ‖W^½ (J_r α + c_r − g)‖²  s.t.  lo_r ≤ α ≤ hi_r,

with W = diag(w) the coordinate weights (zero for coordinates a goal leaves out). The region
with the lowest objective wins; the constraint keeps the answer consistent with the model that
``predict`` applies at α.

:func:`build_first_order` does all the work that does not depend on the goal. For P ≤ 4 the
solve enumerates the faces of each box (see :mod:`pipeline.runtime.boxqp`): each face's
candidate is an affine function of the goal, α = a_rk + G_rk g, so the build stores
a (R, K, P) and G (R, K, P, N) and a solve is one matrix product, a feasibility mask and an
argmin over all R·K candidates. Larger P falls back to the vectorised active-set method. Two
motors with every H positive definite (the usual case) take the branch-free closed form of
:mod:`pipeline.runtime._plane` instead, in chunks of up to 1024 goals (fewer with many regions,
to keep the scratch under 8 MB) that reuse one set of scratch arrays.

numpy and the standard library only.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from pipeline.runtime._plane import PlaneTerms, PlaneWork, plane_terms, solve_plane
from pipeline.runtime.boxqp import ENUMERATE_MAX_P, faces, free_sets, solve_box_qp

__all__ = [
    "FirstOrderProblem",
    "FirstOrderSolution",
    "build_first_order",
    "solve_first_order",
    "solve_one",
    "solve_regions",
]

_CHUNK = 128
"""Goals per chunk in enumerated batch solves, so the (B, R, K, P) candidates stay in cache."""

_PLANE_CHUNK = 1024
"""Most goals per chunk in P = 2 closed-form batch solves, large enough that numpy's per-call
cost is small beside the arithmetic (about 6 MB of scratch for R = 46)."""

_PLANE_SCRATCH = 8 * 2**20
"""Bound on that scratch [bytes]: with many regions the chunks get shorter."""


@dataclass(frozen=True, eq=False)
class FirstOrderProblem:
    """A first-order IK problem with everything independent of the goal precomputed.

    Attributes:
        J: Region Jacobians [m/step], shape (R, N, P).
        c: Region offsets [m], shape (R, N): s(α) = J_r α + c_r.
        lo: Lower region bounds [steps], shape (R, P).
        hi: Upper region bounds [steps], shape (R, P).
        weights: Coordinate weights w ≥ 0, shape (N,).
        H: JᵀWJ per region, shape (R, P, P).
        M: JᵀW per region, shape (R, P, N).
        k: JᵀWc per region, shape (R, P).
        cwc: cᵀWc per region, shape (R,).
        wc: Wc per region, shape (R, N).
        cand_a: Face candidates' offsets, shape (R, K, P) (empty when not enumerating).
        cand_G: Face candidates' gains on the goal, shape (R, K, P, N).
        cand_fixed: For each face, which coordinates sit on a bound, shape (K, P).
        plane: Terms of the P = 2 closed form (:mod:`pipeline.runtime._plane`), when every H is
            positive definite; None otherwise.
    """

    J: np.ndarray
    c: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    weights: np.ndarray
    H: np.ndarray
    M: np.ndarray
    k: np.ndarray
    cwc: np.ndarray
    wc: np.ndarray
    cand_a: np.ndarray
    cand_G: np.ndarray
    cand_fixed: np.ndarray
    plane: PlaneTerms | None = None
    _unit: bool = False
    _masked: dict = field(default_factory=dict, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(R, N, P): regions, shape length, motors."""
        return self.J.shape  # type: ignore[return-value]

    @property
    def unit_weights(self) -> bool:
        """True when every weight is 1 (the plain least-squares objective)."""
        return bool(self._unit)

    @property
    def enumerates(self) -> bool:
        """True when solves enumerate box faces (P ≤ 4)."""
        return self.cand_a.size > 0

    def masked(self, observed: np.ndarray) -> FirstOrderProblem:
        """The same problem with weights zeroed where ``observed`` (N,) is False; cached."""
        observed = np.asarray(observed, dtype=bool)
        if observed.all():
            return self
        key = observed.tobytes()
        with self._lock:
            hit = self._masked.get(key)
        if hit is None:
            hit = build_first_order(self.J, self.c, self.lo, self.hi, self.weights * observed)
            with self._lock:
                if len(self._masked) > 64:
                    self._masked.clear()
                self._masked[key] = hit
        return hit


@dataclass(frozen=True, eq=False)
class FirstOrderSolution:
    """Solutions of a batch of B goals.

    Attributes:
        alpha: Optimal motor positions [steps], shape (B, P).
        objective: ½‖W^½(J α + c − g)‖² at alpha [m²], shape (B,).
        region: Winning region per goal, shape (B,).
        residual: Prediction minus goal, J α + c − g [m], shape (B, N).
        converged: False where the iterative fallback hit its limit, shape (B,).
    """

    alpha: np.ndarray
    objective: np.ndarray
    region: np.ndarray
    residual: np.ndarray
    converged: np.ndarray


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def build_first_order(
    J: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray, weights: np.ndarray | None = None
) -> FirstOrderProblem:
    """Precompute a first-order IK problem over R box regions.

    Args:
        J: Region Jacobians [m/step], shape (R, N, P).
        c: Region offsets [m], shape (R, N).
        lo: Lower region bounds [steps], shape (R, P) or (P,).
        hi: Upper region bounds [steps], shape (R, P) or (P,).
        weights: Coordinate weights ≥ 0, shape (N,); default all ones.

    Raises:
        ValueError: Shapes disagree, a bound is not finite, lo > hi, or a weight is negative.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 3:
        raise ValueError(f"J must have shape (R, N, P), got {J.shape}")
    r, n, p = J.shape
    c = np.asarray(c, dtype=float)
    lo = np.broadcast_to(np.asarray(lo, dtype=float), (r, p))
    hi = np.broadcast_to(np.asarray(hi, dtype=float), (r, p))
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    if c.shape != (r, n) or w.shape != (n,):
        raise ValueError(
            f"c must have shape {(r, n)} and weights {(n,)}; got {c.shape} and {w.shape}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
        raise ValueError("region bounds must be finite with lo ≤ hi")
    if np.any(~np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and non-negative")
    M = np.swapaxes(J, 1, 2) * w  # (R, P, N)
    H = M @ J  # (R, P, P)
    H = 0.5 * (H + np.swapaxes(H, 1, 2))
    k = np.einsum("rpn,rn->rp", M, c)  # (R, P)
    wc = c * w  # (R, N)
    cwc = np.einsum("rn,rn->r", wc, c)  # (R,)
    plane = plane_terms(H, M, k, cwc, wc, lo, hi) if p == 2 else None
    if p <= ENUMERATE_MAX_P:
        cand_a, cand_G, fixed = _face_maps(H, M, k, lo, hi)
    else:
        cand_a, cand_G, fixed = (
            np.empty((r, 0, p)),
            np.empty((r, 0, p, n)),
            np.empty((0, p), dtype=bool),
        )
    fixed = np.ascontiguousarray(fixed, dtype=bool)
    fixed.setflags(write=False)
    return FirstOrderProblem(
        *(_frozen(a) for a in (J, c, lo, hi, w, H, M, k, cwc, wc, cand_a, cand_G)),
        cand_fixed=fixed,
        plane=plane,
        _unit=bool(np.all(w == 1.0)),
    )


def _face_maps(
    H: np.ndarray, M: np.ndarray, k: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each face's minimiser as an affine map of the goal: α = a + G g, with f = k − M g."""
    r, p, n = M.shape
    fc = faces(p)
    cand_a = np.empty((r, len(fc), p))
    cand_G = np.empty((r, len(fc), p, n))
    for free in free_sets(p):
        both = free[:, None] & free[None, :]
        pinv = np.linalg.pinv(np.where(both, H, 0.0), hermitian=True)  # (R, P, P), H_SS⁺ embedded
        gain = pinv @ M  # (R, P, N)
        for j in np.flatnonzero(np.all((fc == 0) == free, axis=1)):
            v = np.where(fc[j] < 0, lo, hi) * ~free  # (R, P)
            # α = v − H_SS⁺ (f + H v) with f = k − M g
            cand_a[:, j] = v - np.einsum("rpq,rq->rp", pinv, k + np.einsum("rpq,rq->rp", H, v))
            cand_G[:, j] = gain
    return cand_a, cand_G, fc != 0


def solve_first_order(problem: FirstOrderProblem, goals: np.ndarray) -> FirstOrderSolution:
    """Solve first-order IK for one goal or a batch; the best region wins.

    Args:
        problem: From :func:`build_first_order`.
        goals: Goal shapes [m], shape (N,) or (B, N), finite wherever the weight is non-zero
            (entries with zero weight are ignored, and may be NaN).

    Returns:
        The solution for a batch, shape (B, ...) (B = 1 for a single goal).
    """
    g = np.atleast_2d(np.asarray(goals, dtype=float))
    w = problem.weights
    if np.any(w == 0):
        g = np.where(w > 0, g, 0.0)  # ignored coordinates: any finite value
    b = g.shape[0]
    if problem.plane is not None:
        r = problem.plane.n_regions
        chunk = max(64, min(_PLANE_CHUNK, _PLANE_SCRATCH // PlaneWork.bytes_per_goal(r)))
        work = PlaneWork(r, min(b, chunk))
        one = partial(_solve_plane, work=work)
    elif problem.enumerates:
        one, chunk = _solve_enumerated, _CHUNK
    else:
        return _solve_active_set(problem, g)
    if b <= chunk:
        return one(problem, g)
    out = FirstOrderSolution(
        np.empty((b, problem.J.shape[2])),
        np.empty(b),
        np.empty(b, dtype=np.int64),
        np.empty_like(g),
        np.ones(b, dtype=bool),
    )
    for i in range(0, b, chunk):
        part = one(problem, g[i : i + chunk])
        for whole, piece in zip(_fields(out), _fields(part), strict=True):
            whole[i : i + chunk] = piece
    return out


def solve_regions(problem: FirstOrderProblem, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every region's own exact optimum for one goal (no winner taken).

    Args:
        problem: From :func:`build_first_order`.
        goal: Goal shape [m], shape (N,), finite where the weight is non-zero.

    Returns:
        alpha per region [steps], shape (R, P), and objective per region [m²], shape (R,).
    """
    pb = problem
    g = np.where(pb.weights > 0, np.asarray(goal, dtype=float), 0.0)
    if pb.enumerates:
        x = _region_candidates(pb, g[None])[0][0]
    else:
        x = solve_box_qp(pb.H, pb.k - pb.M @ g, pb.lo, pb.hi).x
    e = np.einsum("rnp,rp->rn", pb.J, x) + pb.c - g
    return x, 0.5 * np.einsum("rn,n,rn->r", e, pb.weights, e)


def solve_one(
    problem: FirstOrderProblem, goal: np.ndarray
) -> tuple[np.ndarray, int, np.ndarray, float]:
    """The latency path for one goal: (alpha (P,), region, residual (N,), objective).

    Args:
        problem: From :func:`build_first_order`.
        goal: Goal shape [m], shape (N,), zero (or any finite value) where the weight is zero.
    """
    pb = problem
    if pb.plane is None:
        s = solve_first_order(pb, goal)
        return s.alpha[0], int(s.region[0]), s.residual[0], float(s.objective[0])
    a, r = solve_plane(pb.plane, goal)
    resid = pb.J[r] @ a
    resid += pb.c[r]
    resid -= goal
    return a, r, resid, 0.5 * float(resid @ (resid if pb.unit_weights else pb.weights * resid))


def _fields(s: FirstOrderSolution) -> tuple[np.ndarray, ...]:
    return s.alpha, s.objective, s.region, s.residual, s.converged


def _finish(
    pb: FirstOrderProblem, g: np.ndarray, a: np.ndarray, region: np.ndarray
) -> FirstOrderSolution:
    """The exact objective and residual at the chosen α, from the model itself."""
    resid = np.einsum("bnp,bp->bn", pb.J[region], a)
    resid += pb.c[region]
    resid -= g  # (B, N)
    wr = resid if pb.unit_weights else resid * pb.weights
    obj = 0.5 * np.einsum("bn,bn->b", resid, wr)
    return FirstOrderSolution(a, obj, region, resid, np.ones(g.shape[0], dtype=bool))


def _solve_plane(
    pb: FirstOrderProblem, g: np.ndarray, work: PlaneWork | None = None
) -> FirstOrderSolution:
    a, region = solve_plane(pb.plane, g, work)
    return _finish(pb, g, a, region)


def _region_candidates(pb: FirstOrderProblem, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each region's best face candidate: alpha (B, R, P) and objective − ½gᵀWg (B, R)."""
    alpha = pb.cand_a + np.einsum("rkpn,bn->brkp", pb.cand_G, g)  # (B, R, K, P)
    tol = 1e-9 * (pb.hi - pb.lo)[:, None, :]  # (R, 1, P)
    feasible = np.all(
        (alpha >= pb.lo[:, None, :] - tol) & (alpha <= pb.hi[:, None, :] + tol), axis=-1
    )
    f = pb.k - np.einsum("rpn,bn->brp", pb.M, g)  # (B, R, P)
    # ½ αᵀHα + fᵀα + ½ cᵀWc − gᵀWc (the common ½ gᵀWg is left out)
    ha = np.einsum("rpq,brkq->brkp", pb.H, alpha)
    val = np.einsum("brkp,brkp->brk", alpha, 0.5 * ha + f[:, :, None, :])
    val += (0.5 * pb.cwc - g @ pb.wc.T)[:, :, None]
    val = np.where(feasible, val, np.inf)  # (B, R, K)
    k = np.argmin(val, axis=2)  # (B, R)
    best = np.take_along_axis(alpha, k[:, :, None, None], axis=2)[:, :, 0]  # (B, R, P)
    return np.clip(best, pb.lo, pb.hi), np.take_along_axis(val, k[:, :, None], axis=2)[:, :, 0]


def _solve_enumerated(pb: FirstOrderProblem, g: np.ndarray) -> FirstOrderSolution:
    alpha, val = _region_candidates(pb, g)
    region = np.argmin(val, axis=1)
    return _finish(pb, g, alpha[np.arange(g.shape[0]), region], region)


def _solve_active_set(pb: FirstOrderProblem, g: np.ndarray) -> FirstOrderSolution:
    r, n, p = pb.J.shape
    b = g.shape[0]
    f = (pb.k - np.einsum("rpn,bn->brp", pb.M, g)).reshape(b * r, p)
    H = np.broadcast_to(pb.H, (b, r, p, p)).reshape(b * r, p, p)
    lo = np.broadcast_to(pb.lo, (b, r, p)).reshape(b * r, p)
    hi = np.broadcast_to(pb.hi, (b, r, p)).reshape(b * r, p)
    sol = solve_box_qp(H, f, lo, hi, method="active_set")
    x = sol.x.reshape(b, r, p)
    val = sol.value.reshape(b, r) + 0.5 * pb.cwc - g @ pb.wc.T
    region = np.argmin(val, axis=1)
    rows = np.arange(b)
    a = x[rows, region]
    resid = np.einsum("bnp,bp->bn", pb.J[region], a) + pb.c[region] - g
    obj = 0.5 * np.einsum("bn,n,bn->b", resid, pb.weights, resid)
    return FirstOrderSolution(a, obj, region, resid, sol.converged.reshape(b, r).all(axis=1))
