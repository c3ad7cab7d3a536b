"""An independent reference solver for the tendon rod, for tests only (slow, simple).

It integrates the *total* load carried by rod plus tendons, N' = −f and M' = −p' × N (global
frame), instead of Rucker and Webster's strain ODE, recovers the strains at every evaluation
from the algebraic constitutive equation K (w − w*) + Σ τ_i [h_i; r_i × h_i] = [Rᵀ N; Rᵀ M] by
Newton's method, integrates with scipy's adaptive RK45 at tight tolerances, and shoots on the
base load with ``scipy.optimize.least_squares``. Tendons are force-controlled.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from pipeline.rig.rod import RodModel


def _cross(a, b) -> np.ndarray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _tendon_load(rod: RodModel, w: np.ndarray, s: float, tau: np.ndarray) -> np.ndarray:
    out = np.zeros(6)
    for t, tt in zip(rod.tendons, tau, strict=True):
        if tt == 0.0 or s > t.end:
            continue
        r, rd, _ = t.geometry(s)
        pb = w[:3] + _cross(w[3:], r) + rd
        h = pb / np.sqrt(pb @ pb)
        out[:3] += tt * h
        out[3:] += tt * _cross(r, h)
    return out


def _strains(
    rod: RodModel, k6: np.ndarray, target: np.ndarray, s: float, tau: np.ndarray, cache: dict
):
    """Strains w with K (w − w*) + tendon load = target, by chord Newton from the last strains."""
    wstar = np.concatenate([[0.0, 0.0, 1.0], rod.rest_curvature])
    w = cache["w"].copy()
    for attempt in range(2):
        jac = cache.get("jac")
        if jac is None or attempt == 1:  # finite-difference Jacobian, reused while it works
            g = k6 * (w - wstar) + _tendon_load(rod, w, s, tau) - target
            jac = np.empty((6, 6))
            for j in range(6):
                d = np.zeros(6)
                d[j] = 1e-7
                jac[:, j] = (
                    k6 * (w + d - wstar) + _tendon_load(rod, w + d, s, tau) - target - g
                ) / 1e-7
            cache["jac"] = jac
        for _ in range(12):
            g = k6 * (w - wstar) + _tendon_load(rod, w, s, tau) - target
            step = np.linalg.solve(jac, g)
            w = w - step
            if np.max(np.abs(step)) < 1e-12:
                cache["w"] = w
                return w
        w = cache["w"].copy()
    raise RuntimeError("reference strain solve did not converge")


def reference_tip(
    rod: RodModel, tau: np.ndarray, guess: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Tip position (3,) and frame (3, 3) of the rod under fixed tensions ``tau`` (P,).

    ``guess`` is a starting total base load (N, M) in the cube frame, shape (6,).
    """
    bounds = rod.segment_bounds()
    breaks = sorted({*bounds.tolist(), *(t.end for t in rod.tendons)})
    f = rod.weight_per_length()
    wstar = np.concatenate([[0.0, 0.0, 1.0], rod.rest_curvature])

    def k6_at(s: float) -> np.ndarray:
        return rod.stiffness(
            min(int(np.searchsorted(bounds, s, side="right") - 1), rod.segments - 1)
        )

    def shoot(base: np.ndarray):
        y = np.concatenate([rod.base_position, rod.base_rotation.ravel(), base])
        w = wstar.copy()
        for a, b in zip(breaks[:-1], breaks[1:], strict=True):
            k6 = k6_at(0.5 * (a + b))
            mid = 0.5 * (a + b)
            active = np.array(
                [tt if t.end > mid else 0.0 for t, tt in zip(rod.tendons, tau, strict=True)]
            )
            cache = {"w": w}

            def ode(s, y, k6=k6, active=active, cache=cache):
                rot = y[3:12].reshape(3, 3)
                n, m = y[12:15], y[15:18]
                w = _strains(rod, k6, np.concatenate([rot.T @ n, rot.T @ m]), s, active, cache)
                dp = rot @ w[:3]
                uh = np.array([[0, -w[5], w[4]], [w[5], 0, -w[3]], [-w[4], w[3], 0]])
                return np.concatenate([dp, (rot @ uh).ravel(), -f, -_cross(dp, n)])

            sol = solve_ivp(ode, (a, b), y, method="RK45", rtol=1e-8, atol=1e-11)
            y = sol.y[:, -1]
            w = cache["w"]
        return y

    def residual(base: np.ndarray) -> np.ndarray:
        y = shoot(base)
        return np.concatenate([y[12:15] - rod.tip_force, y[15:18] - rod.tip_moment])

    fit = least_squares(residual, guess, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    y = shoot(fit.x)
    return y[:3], y[3:12].reshape(3, 3)
