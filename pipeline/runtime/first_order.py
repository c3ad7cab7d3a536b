"""The exact first-order IK solvers: one adapter per kernel, vectorised over regions and goals.

Each adapter turns an :class:`~pipeline.runtime.problem.IKProblem` and goals into kernel calls
(:mod:`pipeline.runtime.kernels`); :mod:`pipeline.runtime.dispatch` picks one per problem.

* ``plane`` (P = 2, every H positive definite): the branch-free closed form of
  :mod:`~pipeline.runtime.kernels.plane`, in chunks of up to 1024 goals (fewer with many
  regions, to keep the scratch under 8 MB) that reuse one set of scratch arrays.
* ``screen`` (any P, every H positive definite): lower bounds on every region from one
  product with the goal, then face enumeration only in the regions that can win
  (:mod:`pipeline.runtime.screen`).
* ``faces`` (P ≤ 5, some H singular, e.g. a tip goal with fewer coordinates than motors):
  every face's candidate as an affine map of the goal, α = a_rk + G_rk g, one product and an
  argmin over all R·K candidates.
* ``active_set`` (P > 5, some H singular): every region by the polytope active-set kernel.

Polytope regions (k-means cells) are solved exactly by branch and bound
(:func:`solve_polytope_regions`): the box kernel solves each cell's bounding box, which bounds
the cell's objective from below; cells are then solved exactly by the polytope kernel in order
of that bound until it exceeds the best found.

numpy and the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from pipeline.runtime.kernels import (
    PlaneTerms,
    PlaneWork,
    box_qp_2,
    plane_terms,
    solve_box_qp,
    solve_plane,
    solve_polytope_qp,
)
from pipeline.runtime.problem import IKProblem
from pipeline.runtime.result import Solution
from pipeline.runtime.screen import (
    Screen,
    face_polish,
    screen_batch,
    screen_one,
    screen_regions,
    screen_terms,
)

__all__ = [
    "Faces",
    "screen_terms",
    "face_terms",
    "first_order_start",
    "plane_data",
    "region_optima",
    "solve_polytope_regions",
    "SOLVERS",
]

_CHUNK = 128
"""Goals per chunk in enumerated and screened batch solves, so candidates stay in cache."""

_SCREEN_CHUNK = 1024
"""Goals per chunk in screened batch solves: regions' pairs are solved one region at a time,
so long chunks amortise the per-region calls."""

_PLANE_CHUNK = 1024
"""Most goals per chunk in P = 2 closed-form batch solves, large enough that numpy's per-call
cost is small beside the arithmetic (about 6 MB of scratch for R = 46)."""

_PLANE_SCRATCH = 8 * 2**20
"""Bound on that scratch [bytes]: with many regions the chunks get shorter."""


@dataclass(frozen=True, eq=False)
class Faces:
    """Every face's candidate as an affine map of the goal (the ``faces`` kernel), formed
    about the box centres and a reference shape from the weighted Jacobian's SVD
    (:class:`~pipeline.runtime.screen.FacePolish`), so that no condition number is squared.

    Attributes:
        ref: Reference shape [m], shape (N,).
        a: Offsets [steps], shape (R, K, P).
        G: Gains on the goal [steps/m], shape (R, K, P, N): face k's minimiser is
            a_rk + G_rk (g − ref).
        mid: Box centres [steps], shape (R, P).
        k: JᵀW d_r, d_r the centre shape − ref, shape (R, P).
        dwd: ½ d_rᵀW d_r [m²], shape (R,).
        wd: W d_r [m], shape (R, N); with y = α − mid and g' = g − ref a candidate's objective
            − ½g'ᵀWg' is ½yᵀHy + yᵀ(k − JᵀW g') + dwd − g'ᵀwd.
    """

    ref: np.ndarray
    a: np.ndarray
    G: np.ndarray
    mid: np.ndarray
    k: np.ndarray
    dwd: np.ndarray
    wd: np.ndarray


def face_terms(
    J: np.ndarray, c: np.ndarray, weights: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> Faces:
    """Each face's minimiser as an affine map of the goal, α = a + G (g − ref)."""
    fp = face_polish(J, c, weights, lo, hi)
    mid = 0.5 * (lo + hi)
    d = np.einsum("rnp,rp->rn", J, mid) + c - fp.ref  # (R, N)
    wd = d * weights
    out = Faces(
        fp.ref,
        fp.offset,
        np.ascontiguousarray(fp.gain[:, fp.free_set]),
        mid,
        np.einsum("rnp,rn->rp", J, wd),
        0.5 * np.einsum("rn,rn->r", wd, d),
        wd,
    )
    for arr in vars(out).values():
        arr.setflags(write=False)
    return out


def plane_data(
    *terms: np.ndarray, lsq: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
) -> tuple[PlaneTerms, Screen] | None:
    """The ``plane`` kernel's data (its closed form, and the screen for region optima)."""
    plane = plane_terms(*terms)
    return None if plane is None else (plane, screen_terms(*terms, lsq=lsq))


# --- the other kernels -------------------------------------------------------------------


def _plane_batch(pb: IKProblem, g: np.ndarray, work: PlaneWork | None = None) -> Solution:
    a, region = solve_plane(pb.data[0], g, work)
    return pb.solution(g, a, region)


def _plane_one(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    a, r = solve_plane(pb.data[0], g)
    resid = pb.J[r] @ a
    resid += pb.c[r]
    resid -= g
    return (
        a,
        r,
        resid,
        0.5 * float(resid @ (resid if pb.unit_weights else pb.weights * resid)),
        True,
    )


def _face_candidates(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each region's best face candidate: alpha (B, R, P) and objective − ½gᵀWg (B, R)."""
    fc: Faces = pb.data
    gr = g - fc.ref  # (B, N)
    alpha = fc.a + np.einsum("rkpn,bn->brkp", fc.G, gr)  # (B, R, K, P)
    tol = 1e-9 * (pb.hi - pb.lo)[:, None, :]  # (R, 1, P)
    feasible = np.all(
        (alpha >= pb.lo[:, None, :] - tol) & (alpha <= pb.hi[:, None, :] + tol), axis=-1
    )
    y = alpha - fc.mid[:, None]
    f = fc.k - np.einsum("rpn,bn->brp", pb.M, gr)  # (B, R, P)
    # ½ yᵀHy + fᵀy + ½ dᵀWd − g'ᵀWd (the common ½ g'ᵀWg' is left out, then put back)
    hy = np.einsum("rpq,brkq->brkp", pb.H, y)
    val = np.einsum("brkp,brkp->brk", y, 0.5 * hy + f[:, :, None, :])
    common = 0.5 * np.einsum("bn,bn->b", gr, gr * pb.weights) - 0.5 * np.einsum(
        "bn,bn->b", g, g * pb.weights
    )
    val += (fc.dwd - gr @ fc.wd.T + common[:, None])[:, :, None]
    val = np.where(feasible, val, np.inf)  # (B, R, K)
    k = np.argmin(val, axis=2)  # (B, R)
    best = np.take_along_axis(alpha, k[:, :, None, None], axis=2)[:, :, 0]  # (B, R, P)
    return np.clip(best, pb.lo, pb.hi), np.take_along_axis(val, k[:, :, None], axis=2)[:, :, 0]


def _faces_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    alpha, val = _face_candidates(pb, g)
    region = np.argmin(val, axis=1)
    return pb.solution(g, alpha[np.arange(g.shape[0]), region], region)


def _active_set_regions(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sol = solve_box_qp(pb.H, pb.k - pb.M @ g, pb.lo, pb.hi)
    return sol.x, sol.value + 0.5 * pb.cwc - pb.wc @ g


def _active_set_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    parts = [_active_set_regions(pb, goal) for goal in g]
    region = np.array([int(np.argmin(v)) for _, v in parts], dtype=np.int64)
    alpha = np.array([x[k] for (x, _), k in zip(parts, region, strict=True)])
    return pb.solution(g, alpha, region)


def first_order_start(pb: IKProblem, region: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Each goal's first-order optimum inside its own region: α [steps], shape (B, P).

    Args:
        pb: The problem (for a higher-order model: its linearisation).
        region: A region per goal, shape (B,).
        goals: Goal shapes [m], shape (B, N), zero where the weight is zero.
    """
    if pb.kernel == "plane" and goals.shape[0] == 1:  # P = 2, positive definite: floats
        r = int(region[0])
        (h00, h01), (_, h11) = pb.H[r].tolist()
        (lo0, lo1), (hi0, hi1) = pb.data[0].box[r]
        f0, f1 = (pb.k[r] - pb.M[r] @ goals[0]).tolist()
        return np.array([box_qp_2(h00, h01, h11, f0, f1, lo0, hi0, lo1, hi1)])
    H, lo, hi = pb.H[region], pb.lo[region], pb.hi[region]
    f = pb.k[region] - np.einsum("bpn,bn->bp", pb.M[region], goals)
    if pb.kernel == "plane":
        x = box_qp_2(
            H[:, 0, 0], H[:, 0, 1], H[:, 1, 1], f[:, 0], f[:, 1], lo[:, 0], hi[:, 0], lo[:, 1],
            hi[:, 1], clip=np.clip, pick=np.where,
        )  # fmt: skip
        return np.stack(x, axis=1)
    return solve_box_qp(H, f, lo, hi).x


def region_optima(pb: IKProblem, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every region's own exact optimum for one goal (no winner taken).

    Args:
        pb: The problem.
        goal: Goal shape [m], shape (N,), zero where the weight is zero.

    Returns:
        alpha per region [steps], shape (R, P), and objective per region [m²], shape (R,).
    """
    g = np.asarray(goal, dtype=float)
    sc = pb.data[1] if pb.kernel == "plane" else pb.data
    if isinstance(sc, Screen):
        x, val = screen_regions(pb, sc, g)
    elif pb.kernel == "faces":
        xb, vb = _face_candidates(pb, g[None])
        x, val = xb[0], vb[0]
    else:
        x, val = _active_set_regions(pb, g)
    return x, val + 0.5 * float(g @ (pb.weights * g))


def _box_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    """Any box kernel on a batch, in chunks."""
    b = g.shape[0]
    if pb.kernel == "plane":
        r = pb.J.shape[0]
        chunk = max(64, min(_PLANE_CHUNK, _PLANE_SCRATCH // PlaneWork.bytes_per_goal(r)))
        one = partial(_plane_batch, work=PlaneWork(r, min(b, chunk)))
    else:
        one, chunk = _BATCH[pb.kernel], (_SCREEN_CHUNK if pb.kernel == "screen" else _CHUNK)
    if b <= chunk:
        return one(pb, g)
    parts = [one(pb, g[i : i + chunk]) for i in range(0, b, chunk)]
    return Solution(*(np.concatenate(f) for f in zip(*(s.fields() for s in parts), strict=True)))


_BATCH = {"screen": screen_batch, "faces": _faces_batch, "active_set": _active_set_batch}


def _box_one(pb: IKProblem, g: np.ndarray) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    s = _box_batch(pb, g[None])
    return s.alpha[0], int(s.region[0]), s.residual[0], float(s.objective[0]), bool(s.converged[0])


# --- polytope regions --------------------------------------------------------------------


def solve_polytope_regions(
    pb: IKProblem, goal: np.ndarray
) -> tuple[np.ndarray, int, np.ndarray, float, bool]:
    """First-order IK over polytope regions for one goal, exact by branch and bound.

    Args:
        pb: A problem with ``polytope`` set (its box kernel solves the bounding boxes).
        goal: Goal shape [m], shape (N,), zero where the weight is zero.

    Returns:
        (α (P,), region, residual (N,), objective, converged).
    """
    A, b, interior = pb.polytope
    r, n, p = pb.J.shape
    g = np.asarray(goal, dtype=float)
    _, lower = region_optima(pb, g)  # (R,): each cell's bounding box bounds it below
    best, best_r, best_x, ok = np.inf, -1, np.full(p, np.nan), True
    for k in np.argsort(lower, kind="stable"):
        if lower[k] >= best:
            break
        sol = solve_polytope_qp(pb.H[k], pb.k[k] - pb.M[k] @ g, A[k], b[k], x0=interior[k])
        ok &= sol.converged
        e = pb.J[k] @ sol.x + pb.c[k] - g
        obj = 0.5 * float(e @ (pb.weights * e))
        if obj < best:
            best, best_r, best_x = obj, int(k), sol.x
    resid = pb.J[best_r] @ best_x + pb.c[best_r] - g
    return best_x, best_r, resid, best, ok


def _polytope_batch(pb: IKProblem, g: np.ndarray) -> Solution:
    return Solution.stack([solve_polytope_regions(pb, goal) for goal in g])


SOLVERS = {
    "plane": (_plane_one, _box_batch),
    "screen": (screen_one, _box_batch),
    "faces": (_box_one, _box_batch),
    "active_set": (_box_one, _box_batch),
    "polytope": (solve_polytope_regions, _polytope_batch),
}
"""Kernel name → (one goal (N,) → (α, region, residual, objective, converged), goals (B, N) →
:class:`~pipeline.runtime.result.Solution`)."""
