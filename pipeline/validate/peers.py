"""Peers: generic smooth regressors scored beside the local models, never selected or exported.

A user choosing a model would also try a generic regressor of the shape on α, so validate
scores two on the same folds, as reference lines (they have no exact IK, hence no IK columns):

- ``rbf``: the thin-plate spline of :mod:`pipeline.models.spline` (scipy's
  ``RBFInterpolator``, smoothing by inner 3-fold cross-validation inside the training fold);
- ``gp``: scikit-learn's ``GaussianProcessRegressor`` on z-scored α with the kernel
  C · RBF(one length scale per motor) + White, hyperparameters by maximum marginal likelihood
  (L-BFGS from one deterministic start, ``normalize_y``), all outputs sharing the kernel.

Each output is fitted on the samples where it was observed, outputs sharing an observation
pattern together.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from pipeline.config.keys import choices
from pipeline.errors import ConfigError, FitError
from pipeline.models import FitData
from pipeline.models.spline import fit_spline, min_spline_samples
from pipeline.validate.metrics import prediction_errors

__all__ = ["PEERS", "check_peer_sizes", "fit_peer", "min_peer_samples", "score_peer"]

PEERS = choices("validate", "peers")
"""The peers validate knows (declared as ``[validate] peers``' choices)."""

Predictor = Callable[[np.ndarray], np.ndarray]


def min_peer_samples(name: str, n_motors: int) -> int:
    """Fewest training samples peer ``name`` needs on ``n_motors`` motors.

    The spline needs P + 2 in each inner training fold; the GP P + 3, one more than its
    hyperparameters (P length scales, the amplitude and the noise level).
    """
    return min_spline_samples(n_motors) if name == "rbf" else n_motors + 3


def _fit_gp(data: FitData, seed: int) -> Predictor:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    p = data.alpha.shape[1]
    mu = data.alpha.mean(axis=0)
    sd = np.where(data.alpha.std(axis=0) > 0, data.alpha.std(axis=0), 1.0)
    z = (data.alpha - mu) / sd
    seen = np.isfinite(data.shapes)
    patterns, which = np.unique(seen.T, axis=0, return_inverse=True)
    fitted = []
    for k, pattern in enumerate(patterns):
        cols = np.flatnonzero(which.ravel() == k)
        kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.ones(p), (1e-2, 1e2)) + WhiteKernel(
            1e-3, (1e-9, 1.0)
        )
        gp = GaussianProcessRegressor(kernel, normalize_y=True, random_state=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit(z[pattern], data.shapes[pattern][:, cols])
        fitted.append((cols, gp))

    def predict(alpha: np.ndarray) -> np.ndarray:
        q = (np.asarray(alpha, dtype=np.float64) - mu) / sd
        out = np.empty((q.shape[0], data.shapes.shape[1]))
        for cols, gp in fitted:
            out[:, cols] = np.asarray(gp.predict(q)).reshape(q.shape[0], -1)
        return out

    return predict


def fit_peer(name: str, data: FitData, seed: int) -> Predictor:
    """Fit peer ``name`` to ``data``; returns α [steps] (B, P) → shapes [m] (B, N).

    Raises:
        ConfigError: An unknown peer.
        FitError: Too few samples for the peer.
    """
    if name not in PEERS:
        raise ConfigError(f"unknown peer {name!r}; [validate] peers may list {list(PEERS)}")
    need = min_peer_samples(name, data.alpha.shape[1])
    counts = np.isfinite(data.shapes).sum(axis=0)
    if counts.min() < need:
        raise FitError(
            f"the {name} peer needs at least {need} training samples; some output has {int(counts.min())}"
        )
    if name == "rbf":
        return fit_spline(data.alpha, data.shapes, data.lower, data.upper, seed).predict
    return _fit_gp(data, seed)


def score_peer(
    name: str, fold: int, train: FitData, test_alpha: np.ndarray, test_shapes: np.ndarray, seed: int
) -> dict[str, Any]:
    """One cv.csv row of peer ``name`` on a held-out fold (IK columns None: peers have no IK)."""
    t0 = time.perf_counter()
    predict = fit_peer(name, train, seed)
    fit_s = time.perf_counter() - t0
    fwd_mean, fwd_p95 = prediction_errors(predict(test_alpha), test_shapes)
    return {
        "partition": name,
        "order": None,
        "regions": 1,
        "target": "",
        "fold": fold,
        "forward_mean_mm": fwd_mean,
        "forward_p95_mm": fwd_p95,
        "ik_alpha_error": None,
        "ik_residual_mm": None,
        "fit_s": fit_s,
        "ik_query_s": None,
    }


def check_peer_sizes(
    peers: tuple[str, ...], spline_target: bool, n_samples: int, n_motors: int, folds: int
) -> None:
    """Refuse, in one line naming the minimum, a table too small for a peer or the spline target.

    Args:
        peers: The peers to score.
        spline_target: Whether the study fits local models to the spline.
        n_samples: Samples in the table.
        n_motors: Number of motors P.
        folds: Number of folds.

    Raises:
        ConfigError: Too few samples.
    """
    needs = [(f"the {p} peer needs", min_peer_samples(p, n_motors)) for p in peers]
    if spline_target:
        needs.append(("spline-distilled local models need", min_spline_samples(n_motors)))
    for what, need in needs:
        if _train_size(n_samples, folds) < need:
            table = need
            while _train_size(table, folds) < need:
                table += 1
            raise ConfigError(
                f"{what} {need} samples in every training fold, so a table of at least {table} "
                f"samples for {folds} folds; this one has {n_samples}. Record more samples, or "
                'leave them out ([validate] peers = [], targets = ["samples"])'
            )


def _train_size(n_samples: int, folds: int) -> int:
    """Samples in the smallest training fold of ``n_samples`` dealt into ``folds`` folds."""
    return n_samples - -(-n_samples // folds)
