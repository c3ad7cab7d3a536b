"""Where an adaptive plan puts its next samples: where the cross-validated local error is highest.

The decision uses only the camera data: the motor positions of the design samples recorded so
far and the shape vectors ``extract`` found in their frames (:class:`pipeline.models.FitData`);
never the simulator. One placement of ``n`` samples:

1. **Cross-validated error per sample.** The samples are dealt into :data:`FOLDS` folds
   (:func:`pipeline.validate.study.fold_of`, seeded); the pipeline's own first-order tree model
   (:func:`pipeline.models.fit_model`, :func:`cv_regions` leaves) is fitted on the other folds
   and each held-out sample's forward error e_i [mm] is its mean marker distance
   (:func:`pipeline.validate.metrics.marker_distances_mm`).
2. **Local error** at a point c of the motor box: ê(c), the mean e_i of the P + 1 recorded
   samples nearest to c, in the box normalised to [0, 1] per motor.
3. **Greedy placement.** Candidates are :data:`CANDIDATES` scrambled Sobol points of the box
   (seeded by the plan seed and the round), each one's projection on its nearest face, and the
   3^P lattice of corners, edge and face centres (held-out targets reach the faces, and a fit
   extrapolates there). Each pick is the candidate of largest ê(c) d(c)^P, d(c) being its
   distance to the nearest sample: the local error times the volume of the gap around c, so a
   round spreads over the error's hot spots instead of piling onto one. A pick counts as a
   sample for the distances of the next picks.

Every step is deterministic (seeded folds, tree and Sobol points; ties to the first
candidate), so the same recorded samples always give the same placement: a resumed adaptive
recording recomputes its plan from its segments exactly.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.stats import qmc

from pipeline.models.features import n_terms
from pipeline.models.fit import FitConfig, FitData, fit_model
from pipeline.validate.metrics import marker_distances_mm
from pipeline.validate.study import fold_of

__all__ = ["CANDIDATES", "FOLDS", "cv_errors", "cv_regions", "min_first_batch", "place"]

FOLDS = 5
"""Folds of the cross-validation that measures the local error."""

CANDIDATES = 4096
"""Sobol candidates per placement (each also projected on its nearest face)."""


def cv_regions(n_train: int, n_motors: int) -> int:
    """Leaves of the tree the error is measured with: three leaves' worth of samples per leaf.

    A coarse tree errs most where the shape curves most, which is where samples are needed.
    """
    return max(1, n_train // (3 * (n_terms(n_motors, 1) + 1)))


def min_first_batch(n_motors: int) -> int:
    """Fewest samples a placement can cross-validate: every training fold fits one region."""
    need = n_terms(n_motors, 1) + 1  # the tree's smallest leaf
    return -(-need * FOLDS // (FOLDS - 1))


def cv_errors(data: FitData, seed: int) -> np.ndarray:
    """Held-out forward error of every sample [mm], shape (S,) (NaN: none of its markers seen).

    Args:
        data: The recorded design samples (camera data).
        seed: Seed of the fold split.
    """
    s, p = data.alpha.shape
    fold = fold_of(s, FOLDS, seed)
    n_train = s - -(-s // FOLDS)
    config = FitConfig(
        order=1, partition="tree", regions=cv_regions(n_train, p), selector=False, seed=seed
    )
    err = np.full(s, np.nan)
    for k in range(FOLDS):
        test = np.flatnonzero(fold == k)
        model = fit_model(data.subset(np.flatnonzero(fold != k)), config)
        d = marker_distances_mm(model.predict(data.alpha[test]), data.shapes[test])  # (B, M)
        seen = np.isfinite(d)
        err[test] = np.where(
            seen.any(axis=1),
            np.where(seen, d, 0.0).sum(axis=1) / np.maximum(seen.sum(1), 1),
            np.nan,
        )
    return err


def _candidates(lo: np.ndarray, hi: np.ndarray, seed: int, round_: int) -> np.ndarray:
    """Candidate points in the unit box, shape (C, P), whole steps of the box, no duplicates."""
    p = lo.size
    u = qmc.Sobol(d=p, scramble=True, rng=np.random.default_rng([seed, 0xADA, round_])).random(
        CANDIDATES
    )
    face = u.copy()
    axis = np.argmin(np.minimum(u, 1.0 - u), axis=1)
    rows = np.arange(u.shape[0])
    face[rows, axis] = np.rint(u[rows, axis])
    lattice = np.array(list(itertools.product((0.0, 0.5, 1.0), repeat=p)))
    z = np.concatenate([lattice, u, face])
    steps = np.rint(lo + z * (hi - lo)).astype(np.int64)
    _, first = np.unique(steps, axis=0, return_index=True)
    return steps[np.sort(first)]


def _unit(alpha: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    span = np.where(hi > lo, hi - lo, 1).astype(np.float64)
    return (np.asarray(alpha, dtype=np.float64) - lo) / span


def place(
    data: FitData, lo: np.ndarray, hi: np.ndarray, n: int, seed: int, round_: int
) -> np.ndarray:
    """The next ``n`` samples of an adaptive plan (see the module docstring).

    Args:
        data: The design samples recorded so far, with their extracted shapes.
        lo: Lowest position per motor [steps], shape (P,).
        hi: Highest position per motor [steps], shape (P,).
        n: Samples to place (>= 0).
        seed: The plan seed.
        round_: Which placement this is (1, 2, ...): its own Sobol candidates.

    Returns:
        Positions [steps], int64, shape (n, P), in the order picked; none repeats a recorded
        sample or another pick (unless the box has fewer whole-step points than asked for).
    """
    lo, hi = np.asarray(lo, np.int64), np.asarray(hi, np.int64)
    p = lo.size
    err = cv_errors(data, seed)
    ok = np.isfinite(err)
    known = _unit(data.alpha[ok], lo, hi)  # (S', P)
    cand = _candidates(lo, hi, seed, round_)
    zc = _unit(cand, lo, hi)  # (C, P)
    dist = np.linalg.norm(zc[:, None, :] - known[None, :, :], axis=2)  # (C, S')
    k = min(p + 1, known.shape[0])
    near = np.argpartition(dist, k - 1, axis=1)[:, :k] if k < known.shape[0] else None
    local = err[ok][near].mean(axis=1) if near is not None else np.full(len(cand), err[ok].mean())
    gap = np.linalg.norm(zc[:, None, :] - _unit(data.alpha, lo, hi)[None, :, :], axis=2).min(
        axis=1
    )  # (C,): every recorded sample counts, seen or not
    picks = []
    for _ in range(n):
        j = int(np.argmax(local * gap**p))
        picks.append(j)
        gap = np.minimum(gap, np.linalg.norm(zc - zc[j], axis=1))
    return cand[picks].reshape(n, p)
