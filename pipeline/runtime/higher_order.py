"""Higher-order IK inside one region: projected Levenberg–Marquardt on the region's polynomial.

For a polynomial model of order k > 1 the objective ½‖W^½(s_r(α) − g)‖² is not quadratic.
It is minimised over one region by Levenberg–Marquardt (Moré, "The Levenberg–Marquardt
algorithm: implementation and theory", 1978) in the region's normalised coordinates
z = (α − centre_r) / scale_r, where the polynomial is well conditioned. Each step solves the
damped Gauss–Newton model exactly *with the region's constraints* (the P = 2 closed form or
the box QP kernel for boxes, the polytope kernel for k-means cells), so every iterate stays in
the region whose polynomial is used. The damping starts at :data:`MU0`, rises after a
rejected step and follows the gain ratio after an accepted one (Nielsen 1999). It stops when
the Gauss–Newton model predicts a decrease below ``ftol`` times the objective: the point is
then stationary for the constrained problem to that accuracy.

What makes a query cheap: the derivatives of a polynomial are polynomials of lower degree, so
:func:`poly_terms` rewrites s and ∂s/∂z_p in the one monomial basis, and one product
φ(z) @ C_r, φ the T monomials, gives the residual row and the P Jacobian rows; one more
product gives their Gram matrix, which holds 2f, the gradient and JᵀWJ at once. A single goal
takes about five numpy calls per iteration, the rest is arithmetic on Python floats; a batch
runs the same iteration on (B, ·) arrays, each goal with its own damping.

numpy and the standard library only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.runtime.kernels import box_qp_2, solve_box_qp, solve_polytope_qp
from pipeline.runtime.result import Solution

__all__ = ["POLICIES", "PolyTerms", "poly_terms", "refine", "refine_batch"]

POLICIES = ("tree", "first_order", "best")
"""Region choices for higher-order IK: the selector tree's pick, the first-order solution's
region, or the best few regions of the first-order solution."""

MAX_ITER = 100
"""Steps tried per goal and region before the solve reports it did not converge."""

FTOL = 1e-10
"""Stop when the Gauss–Newton model predicts a decrease below FTOL × the objective."""

_ABS = 1e-30
"""…or below this many m² (a goal the model reaches exactly)."""

MU0 = 1.0
"""Initial damping from the region's centre, relative to the diagonal of JᵀWJ: short first
steps, which keep to the basin the descent direction points into (what scipy's ``trf`` finds
from the same start); then updated by the gain ratio (Nielsen, "Damping parameter in
Marquardt's method", IMM-REP-1999-05)."""

MU0_NEAR = 1e-3
"""Initial damping from the first-order optimum, which is usually close: nearly Gauss–Newton."""


@dataclass(frozen=True, eq=False)
class PolyTerms:
    """A model's polynomials in one monomial basis, for LM in normalised coordinates.

    Attributes:
        exponents: Monomial exponents, shape (T, P), graded (constant first).
        coef: Per region, shape (R, T, (1 + P) N): ``φ(z) @ coef[r]`` stacks s(z) [m] and
            ∂s/∂z_p [m] for p = 1..P, each of length N.
        centre, scale: α = centre + scale z [steps], shape (R, P).
        zlo, zhi: The region's box in z, shape (R, P).
        recipe: For t ≥ 1, (parent, p) with φ_t = φ_parent z_p (a Python list, for one goal).
    """

    exponents: np.ndarray
    coef: np.ndarray
    centre: np.ndarray
    scale: np.ndarray
    zlo: np.ndarray
    zhi: np.ndarray
    recipe: tuple[tuple[int, int], ...]

    @property
    def n_motors(self) -> int:
        """P."""
        return int(self.exponents.shape[1])


def poly_terms(model, lo: np.ndarray, hi: np.ndarray) -> PolyTerms:
    """The terms of a :class:`~pipeline.runtime.model.LocalPolyModel` with region boxes lo, hi (R, P)."""
    e = np.asarray(model.exponents)
    t, p = e.shape
    r, _, n = model.coef.shape
    index = {tuple(row): i for i, row in enumerate(e.tolist())}
    coef = np.zeros((r, t, (1 + p) * n))
    coef[:, :, :n] = model.coef
    coef[:, 0, :n] += model.s0
    for i, row in enumerate(e.tolist()):
        for q in range(p):
            if row[q]:
                lower = list(row)
                lower[q] -= 1
                j = index[tuple(lower)]
                coef[:, j, (1 + q) * n : (2 + q) * n] += row[q] * model.coef[:, i]
    recipe = []
    for row in e.tolist()[1:]:
        q = next(i for i, v in enumerate(row) if v)
        lower = list(row)
        lower[q] -= 1
        recipe.append((index[tuple(lower)], q))
    centre, scale = np.asarray(model.centre, float), np.asarray(model.scale, float)
    out = PolyTerms(
        e,
        coef,
        centre,
        scale,
        (lo - centre) / scale,
        (hi - centre) / scale,
        tuple(recipe),
    )
    for a in (out.coef, out.zlo, out.zhi):
        a.setflags(write=False)
    return out


def _phi(recipe: tuple[tuple[int, int], ...], z: list) -> list:
    """The monomials φ(z) of one point z (P floats), as T floats, then −1 (the goal's row)."""
    phi = [1.0]
    for parent, q in recipe:
        phi.append(phi[parent] * z[q])
    phi.append(-1.0)
    return phi


def _gram(coef: np.ndarray, phi: list, w: np.ndarray | None, p: int, n: int) -> tuple:
    """Residual row (N,) and the Gram matrix [e, J_1..J_P] W [e, J_1..J_P]ᵀ as nested lists,
    from the monomials φ (T floats, then −1 for the goal row of ``coef``, see :func:`refine`)."""
    y = np.dot(np.fromiter(phi, float, len(phi)), coef)  # fromiter: far cheaper than a list
    y = y.reshape(1 + p, n)
    gram = np.dot(y, y.T) if w is None else np.dot(y * w, y.T)  # np.dot: cheaper than @ here
    return y[0], gram.tolist()


def _plane_step(lo: list, hi: list):
    """P = 2 in a box: the damped Gauss–Newton step by the closed form, on Python floats."""
    lo0, lo1 = lo
    hi0, hi1 = hi

    def step(gram: list, mu: float, z: list) -> tuple[list, float]:
        _, a, b = gram[0]
        h00, h01 = gram[1][1], gram[1][2]
        h11 = gram[2][2]
        z0, z1 = z
        x0, x1 = box_qp_2(
            h00 + mu * max(h00, 1e-300), h01, h11 + mu * max(h11, 1e-300), a, b,
            lo0 - z0, hi0 - z0, lo1 - z1, hi1 - z1,
        )  # fmt: skip
        pred = -(a * x0 + b * x1) - 0.5 * (h00 * x0 * x0 + 2.0 * h01 * x0 * x1 + h11 * x1 * x1)
        return [min(max(z0 + x0, lo0), hi0), min(max(z1 + x1, lo1), hi1)], pred

    return step


def _box_step(lo: list, hi: list, p: int):
    """Any P in a box: the damped Gauss–Newton step by the box QP kernel."""
    zlo, zhi = np.array(lo), np.array(hi)

    def step(gram: list, mu: float, z: list) -> tuple[list, float]:
        G = np.array(gram)
        grad, H = G[1:, 0], G[1:, 1:]
        Hd = H + np.diag(mu * np.maximum(np.diagonal(H), 1e-300))
        zz = np.array(z)
        delta = solve_box_qp(Hd[None], grad[None], (zlo - zz)[None], (zhi - zz)[None]).x[0]
        pred = -float(grad @ delta) - 0.5 * float(delta @ H @ delta)
        return np.minimum(np.maximum(zz + delta, zlo), zhi).tolist(), pred

    return step


def _polytope_step(polytope: tuple[np.ndarray, np.ndarray], centre, scale, p: int):
    """A k-means cell A α ≤ b, in z: (A·scale) z ≤ b − A centre, by the polytope kernel."""
    az = polytope[0] * scale
    bz = polytope[1] - polytope[0] @ centre

    def step(gram: list, mu: float, z: list) -> tuple[list, float]:
        G = np.array(gram)
        grad, H = G[1:, 0], G[1:, 1:]
        Hd = H + np.diag(mu * np.maximum(np.diagonal(H), 1e-300))
        zz = np.array(z)
        delta = solve_polytope_qp(Hd, grad, az, bz - az @ zz, x0=np.zeros(p)).x
        pred = -float(grad @ delta) - 0.5 * float(delta @ H @ delta)
        return (zz + delta).tolist(), pred

    return step


def refine(
    terms: PolyTerms,
    region: int,
    goal: np.ndarray,
    weights: np.ndarray | None = None,
    polytope: tuple[np.ndarray, np.ndarray] | None = None,
    start: np.ndarray | None = None,
    mu0: float = MU0,
) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Projected Levenberg–Marquardt for one goal inside one region.

    Args:
        terms: From :func:`poly_terms`.
        region: The region r whose polynomial is minimised.
        goal: Goal shape [m], shape (N,), zero where the weight is zero.
        weights: Coordinate weights ≥ 0, shape (N,); None for all ones.
        polytope: The region as (A (m, P), b (m,)) with A α ≤ b; None for its box.
        start: Starting motor positions [steps], shape (P,), inside the region; default its
            box centre.
        mu0: Initial damping (relative to the diagonal of JᵀWJ).

    Returns:
        α [steps] (P,), residual s(α) − g [m] (N,), objective [m²], converged.
    """
    p = terms.n_motors
    t, k = terms.coef.shape[1:]
    n = k // (1 + p)
    coef = np.zeros((t + 1, k))  # the region's coefficients and the goal: s − g = [φ, −1] @ coef
    coef[:t] = terms.coef[region]
    coef[t, :n] = goal
    lo, hi = terms.zlo[region].tolist(), terms.zhi[region].tolist()
    centre, scale = terms.centre[region], terms.scale[region]
    if start is None:
        z = [0.5 * (a + b) for a, b in zip(lo, hi, strict=True)]
    else:
        z = ((np.asarray(start, dtype=float) - centre) / scale).tolist()
        if polytope is None:
            z = [min(max(v, a), b) for v, a, b in zip(z, lo, hi, strict=True)]
    if polytope is not None:
        step = _polytope_step(polytope, centre, scale, p)
    elif p == 2:
        step = _plane_step(lo, hi)
    else:
        step = _box_step(lo, hi, p)
    recipe = terms.recipe
    e, gram = _gram(coef, _phi(recipe, z), weights, p, n)
    f = 0.5 * gram[0][0]
    mu, nu = mu0, 2.0
    converged = False
    for _ in range(MAX_ITER):
        trial, pred = step(gram, mu, z)
        if pred <= FTOL * f + _ABS:
            converged = True
            break
        e_new, gram_new = _gram(coef, _phi(recipe, trial), weights, p, n)
        f_new = 0.5 * gram_new[0][0]
        if f_new <= f:
            rho = (f - f_new) / pred
            z, e, gram, f = trial, e_new, gram_new, f_new
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
        else:
            mu, nu = max(mu, 1e-3) * nu, 2.0 * nu
            if mu > 1e16:  # no descent left at this accuracy: a constrained minimum
                converged = True
                break
    alpha = centre + scale * np.array(z)
    return alpha, e, f, converged


def _monomials(z: np.ndarray, exponents: np.ndarray) -> np.ndarray:
    return np.prod(z[:, None, :] ** exponents[None, :, :], axis=2)  # (B, T)


def refine_batch(
    terms: PolyTerms,
    region: np.ndarray,
    goals: np.ndarray,
    weights: np.ndarray | None = None,
    start: np.ndarray | None = None,
) -> Solution:
    """:func:`refine` for B goals at once, each in its own box region, vectorised over goals.

    Args:
        terms: From :func:`poly_terms`.
        region: Region per goal, shape (B,).
        goals: Goal shapes [m], shape (B, N), zero where the weight is zero.
        weights: Coordinate weights, shape (B, N), or None for all ones.
        start: A second starting point per goal [steps], shape (B, P): each goal is refined
            from its region's centre and from there, and the better answer kept.

    Returns:
        The solutions (residual zero where the weight is zero).
    """
    if start is not None:
        b = goals.shape[0]
        both = _refine_batch(
            terms,
            np.concatenate([region, region]),
            np.concatenate([goals, goals]),
            None if weights is None else np.concatenate([weights, weights]),
            np.concatenate(
                [
                    0.5 * (terms.zlo[region] + terms.zhi[region]),
                    (start - terms.centre[region]) / terms.scale[region],
                ]
            ),
            np.repeat([MU0, MU0_NEAR], b),
        )
        first, second = (
            Solution(*(a[s] for a in both.fields())) for s in (slice(b), slice(b, None))
        )
        return first.or_better(second)
    centre = 0.5 * (terms.zlo[region] + terms.zhi[region])
    return _refine_batch(terms, region, goals, weights, centre, np.full(goals.shape[0], MU0))


def _refine_batch(
    terms: PolyTerms,
    region: np.ndarray,
    goals: np.ndarray,
    weights: np.ndarray | None,
    z: np.ndarray,
    mu: np.ndarray,
) -> Solution:
    b, n = goals.shape
    p = terms.n_motors
    lo, hi = terms.zlo[region], terms.zhi[region]  # (B, P)
    z = np.clip(z, lo, hi)
    coef = terms.coef[region]  # (B, T, (1 + P) N)

    def gram(zs: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y = np.einsum("bt,btk->bk", _monomials(zs, terms.exponents), coef[rows])
        y = y.reshape(-1, 1 + p, n)
        y[:, 0] -= goals[rows]
        yw = y if weights is None else y * weights[rows][:, None, :]
        return y[:, 0], yw @ np.swapaxes(y, 1, 2)  # (B, N), (B, 1 + P, 1 + P)

    e, G = gram(z, np.arange(b))
    mu, nu = mu.astype(float), np.full(b, 2.0)
    active = np.arange(b)
    converged = np.zeros(b, dtype=bool)
    eye = np.eye(p)
    for _ in range(MAX_ITER):
        if not active.size:
            break
        Ga = G[active]
        f = 0.5 * Ga[:, 0, 0]
        grad, H = Ga[:, 1:, 0], Ga[:, 1:, 1:]
        d = np.maximum(np.diagonal(H, axis1=1, axis2=2), 1e-300)
        Hd = H + mu[active, None, None] * d[:, :, None] * eye
        za = z[active]
        dl, dh = lo[active] - za, hi[active] - za
        if p == 2:
            x0, x1 = box_qp_2(
                Hd[:, 0, 0], Hd[:, 0, 1], Hd[:, 1, 1], grad[:, 0], grad[:, 1],
                dl[:, 0], dh[:, 0], dl[:, 1], dh[:, 1], clip=np.clip, pick=np.where,
            )  # fmt: skip
            delta = np.stack([x0, x1], axis=1)
        else:
            delta = solve_box_qp(Hd, grad, dl, dh).x
        pred = -np.einsum("bp,bp->b", grad, delta) - 0.5 * np.einsum(
            "bp,bpq,bq->b", delta, H, delta
        )
        stop = pred <= FTOL * f + _ABS
        converged[active[stop]] = True
        go = ~stop
        active, delta, f, pred = active[go], delta[go], f[go], pred[go]
        if not active.size:
            break
        trial = np.clip(z[active] + delta, lo[active], hi[active])
        e_new, G_new = gram(trial, active)
        f_new = 0.5 * G_new[:, 0, 0]
        better = f_new <= f
        acc = active[better]
        rho = (f[better] - f_new[better]) / pred[better]
        z[acc], e[acc], G[acc] = trial[better], e_new[better], G_new[better]
        mu[acc] *= np.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
        nu[acc] = 2.0
        rej = active[~better]
        mu[rej] = np.maximum(mu[rej], 1e-3) * nu[rej]
        nu[rej] *= 2.0
        give_up = rej[mu[rej] > 1e16]
        converged[give_up] = True
        active = active[~np.isin(active, give_up)]
    alpha = terms.centre[region] + terms.scale[region] * z
    resid = e if weights is None else np.where(weights > 0, e, 0.0)
    obj = 0.5 * G[:, 0, 0]
    return Solution(alpha, np.asarray(region, dtype=np.int64), resid, obj, converged)
