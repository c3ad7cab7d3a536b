"""The local polynomial model: one polynomial of total degree k per region of the motor box.

For motor positions alpha [steps], shape (P,), the model finds the region r that holds alpha
(:class:`~pipeline.runtime.partition.Partition`), normalises it with that region's own
``z = (alpha - centre[r]) / scale[r]`` (the region's box mapped to [-1, 1] per motor, which
keeps high-order fits in small regions well conditioned) and predicts the shape vector [m],
shape (N,)::

    s(alpha) = s0 + sum_t coef[r, t, :] * prod_p z_p ** exponents[t, p]

``exponents`` (T, P) lists the monomials of total degree <= k in graded order: row 0 is the
constant, rows 1..P are z_1..z_P, then degree 2 and up. ``coef`` (R, T, N) holds the fitted
coefficients of the displacement u = s - s0 in metres. An optional *selector* is a decision
tree over shape vectors (``pipeline.runtime._tree`` layout, thresholds in metres) whose
leaves name the region a goal shape most likely comes from, so higher-order IK can pick a
region in O(depth) instead of trying all R.

numpy and the standard library only: the IK runtime imports this module. Fitting lives in
``pipeline.models``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from pipeline.errors import BundleError, IKError
from pipeline.runtime._npz import read_npz, write_npz
from pipeline.runtime._tree import walk_tree
from pipeline.runtime.partition import Partition

__all__ = ["MODEL_SCHEMA", "MODEL_SCHEMA_VERSION", "Selector", "LocalPolyModel", "monomials"]

MODEL_SCHEMA = "softik.model"
MODEL_SCHEMA_VERSION = 1


def monomials(z: np.ndarray, exponents: np.ndarray) -> np.ndarray:
    """Monomials of normalised motor positions.

    Args:
        z: Normalised motor positions, shape (B, P).
        exponents: Exponents, shape (T, P), int.

    Returns:
        ``prod_p z[b, p] ** exponents[t, p]``, shape (B, T).
    """
    return np.prod(z[:, None, :] ** exponents[None, :, :], axis=2)


@dataclass(frozen=True, eq=False)
class Selector:
    """Shape → region decision tree (scikit-learn layout, see ``pipeline.runtime._tree``).

    Attributes:
        feature: Shape-vector entry tested at each node, shape (K,), int.
        threshold: Threshold [m], shape (K,).
        left, right: Children, shape (K,), -1 at leaves.
        nan_left: Where a NaN goal entry goes at each node, shape (K,), bool.
        region: Region named by each leaf, shape (K,), -1 at inner nodes.
    """

    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    nan_left: np.ndarray
    region: np.ndarray

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            getattr(self, name).setflags(write=False)


@dataclass(frozen=True, eq=False)
class LocalPolyModel:
    """Per-region polynomials over a partition of the motor box (see the module docstring).

    Attributes:
        partition: The regions; ``partition.lower``/``upper`` are the motor limits [steps].
        exponents: Monomial exponents, shape (T, P), int64, graded (constant first).
        coef: Coefficients of u = s - s0 [m] per region and monomial, shape (R, T, N).
        centre: Normalisation centre of each region [steps], shape (R, P).
        scale: Normalisation half-width of each region [steps], shape (R, P), > 0.
        s0: Rest shape [m], shape (N,).
        marker_ids: Marker ids, shape (M,), int64; entries 3j..3j+2 of s are marker j's x, y, z.
        selector: Shape → region tree, or None.
    """

    partition: Partition
    exponents: np.ndarray
    coef: np.ndarray
    centre: np.ndarray
    scale: np.ndarray
    s0: np.ndarray
    marker_ids: np.ndarray
    selector: Selector | None = None

    def __post_init__(self) -> None:
        r, t, n = self.coef.shape
        if r != self.partition.n_regions or self.exponents.shape != (t, self.partition.n_motors):
            raise ValueError(
                f"coef (R, T, N) = {self.coef.shape} does not match the partition and exponents"
            )
        if self.s0.shape != (n,) or 3 * self.marker_ids.shape[0] != n:
            raise ValueError(f"s0 must be (N,) = ({n},) and N = 3 * number of markers")
        if (
            self.centre.shape != (r, self.exponents.shape[1])
            or self.scale.shape != self.centre.shape
        ):
            raise ValueError(
                f"centre and scale must have shape (R, P) = ({r}, {self.exponents.shape[1]})"
            )
        if not np.all(self.scale > 0):
            raise ValueError("normalisation scales must be > 0")
        for arr in (self.exponents, self.coef, self.centre, self.scale, self.s0, self.marker_ids):
            arr.setflags(write=False)

    @cached_property
    def order(self) -> int:
        """Total degree k of the polynomials (computed once: solvers ask on every goal)."""
        return int(self.exponents.sum(axis=1).max())

    @property
    def n_regions(self) -> int:
        """Number of regions R."""
        return self.partition.n_regions

    @property
    def lower(self) -> np.ndarray:
        """Lower motor limits [steps], shape (P,)."""
        return self.partition.lower

    @property
    def upper(self) -> np.ndarray:
        """Upper motor limits [steps], shape (P,)."""
        return self.partition.upper

    def region_of(self, alpha: np.ndarray) -> np.ndarray | int:
        """Region holding ``alpha`` [steps], shape (P,) → int, or (B, P) → (B,) int64.

        Points outside the motor box are clipped to it first.
        """
        a = np.asarray(alpha, dtype=np.float64)
        r = self.partition.region_of(np.atleast_2d(a))
        return int(r[0]) if a.ndim == 1 else r

    def _batch(
        self, alpha: np.ndarray, region: np.ndarray | int | None
    ) -> tuple[np.ndarray, np.ndarray]:
        a = np.atleast_2d(np.asarray(alpha, dtype=np.float64))
        if region is None:
            r = self.partition.region_of(a)
        else:
            r = np.broadcast_to(np.asarray(region, dtype=np.int64), (a.shape[0],))
        return a, r

    def predict(self, alpha: np.ndarray, region: np.ndarray | int | None = None) -> np.ndarray:
        """Predicted shape [m].

        Args:
            alpha: Motor positions [steps], shape (P,) or (B, P). Not clipped: a point outside
                the box is extrapolated with the model of the region it clips to.
            region: Evaluate the polynomial of this region (int, or shape (B,)) instead of the
                region that holds each point; lets a solver evaluate a region's model on its
                closed box, boundary included.

        Returns:
            Shapes, shape (N,) for one point or (B, N).
        """
        a, r = self._batch(alpha, region)
        phi = monomials((a - self.centre[r]) / self.scale[r], self.exponents)  # (B, T)
        s = self.s0 + np.einsum("bt,btn->bn", phi, self.coef[r])
        return s[0] if np.ndim(alpha) == 1 else s

    def jacobian(self, alpha: np.ndarray, region: np.ndarray | int | None = None) -> np.ndarray:
        """Analytic ds/dalpha [m/step].

        Args:
            alpha: Motor positions [steps], shape (P,) or (B, P).
            region: As in :meth:`predict`.

        Returns:
            Jacobians, shape (N, P) for one point or (B, N, P).
        """
        a, r = self._batch(alpha, region)
        z = (a - self.centre[r]) / self.scale[r]  # (B, P)
        e = self.exponents
        dphi = np.empty((a.shape[0], e.shape[0], e.shape[1]))  # (B, T, P)
        for p in range(e.shape[1]):
            lowered = e.copy()
            lowered[:, p] = np.maximum(e[:, p] - 1, 0)
            dphi[:, :, p] = e[:, p] * monomials(z, lowered) / self.scale[r, p][:, None]
        jac = np.einsum("btp,btn->bnp", dphi, self.coef[r])
        return jac[0] if np.ndim(alpha) == 1 else jac

    def first_order_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """Each region's affine model in steps: s ≈ J[r] @ alpha + c[r] inside region r.

        Returns:
            ``J`` [m/step], shape (R, N, P), and ``c`` [m], shape (R, N).

        Raises:
            IKError: The model is not first order (use :meth:`jacobian` to linearise).
        """
        p = self.partition.n_motors
        if self.order != 1:
            raise IKError(
                f"first_order_terms needs an order-1 model; this one has order {self.order}"
            )
        jac = (
            np.transpose(self.coef[:, 1 : p + 1, :], (0, 2, 1)) / self.scale[:, None, :]
        )  # (R, N, P)
        c = self.s0 + self.coef[:, 0, :] - np.einsum("rnp,rp->rn", jac, self.centre)  # (R, N)
        return jac, c

    def select_region(self, goal: np.ndarray) -> np.ndarray | int:
        """Region the selector tree picks for a goal shape.

        Args:
            goal: Goal shape [m], shape (N,) or (B, N); NaN entries follow the branch that
                held more training samples.

        Returns:
            Region index (int) or indices, shape (B,).

        Raises:
            IKError: The model was fitted without a selector.
        """
        if self.selector is None:
            raise IKError(
                "this model has no region selector; use the region of the first-order solution"
            )
        g = np.atleast_2d(np.asarray(goal, dtype=np.float64))
        sel = self.selector
        leaf = walk_tree(sel.feature, sel.threshold, sel.left, sel.right, g, sel.nan_left)
        r = sel.region[leaf]
        return int(r[0]) if np.ndim(goal) == 1 else r

    def manifest(self) -> dict[str, Any]:
        """The JSON fields that describe the model (stored beside its arrays)."""
        return {
            "schema": MODEL_SCHEMA,
            "schema_version": MODEL_SCHEMA_VERSION,
            "partition": self.partition.kind,
            "order": self.order,
            "regions": self.n_regions,
            "normalisation": {
                "kind": "per_region",
                "z": "(alpha - centre[r]) / scale[r]",
                "arrays": ["centre", "scale"],
            },
            "motor_limits": np.stack([self.lower, self.upper], axis=1).tolist(),
            "marker_ids": self.marker_ids.tolist(),
            "units": {"alpha": "steps", "position": "m"},
            "selector": self.selector is not None,
        }

    def to_arrays(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """All arrays (plain numeric, no pickle) and the manifest fields, for an ``.npz``."""
        arrays = dict(self.partition.to_arrays())
        arrays.update(
            exponents=self.exponents,
            coef=self.coef,
            centre=self.centre,
            scale=self.scale,
            s0=self.s0,
            marker_ids=self.marker_ids,
        )
        if self.selector is not None:
            for name in Selector.__dataclass_fields__:
                arrays[f"selector_{name}"] = getattr(self.selector, name)
        return arrays, self.manifest()

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], manifest: dict[str, Any]) -> LocalPolyModel:
        """Rebuild a model from :meth:`to_arrays` output.

        Raises:
            BundleError: The manifest is of another schema or version, or arrays are missing
                or inconsistent.
        """
        if (
            manifest.get("schema") != MODEL_SCHEMA
            or manifest.get("schema_version") != MODEL_SCHEMA_VERSION
        ):
            raise BundleError(
                f"not a softik model of schema version {MODEL_SCHEMA_VERSION} "
                f"(found {manifest.get('schema')!r} version {manifest.get('schema_version')!r}); re-run softik fit"
            )
        try:
            selector = None
            if manifest.get("selector"):
                selector = Selector(
                    **{n: arrays[f"selector_{n}"] for n in Selector.__dataclass_fields__}
                )
            return cls(
                partition=Partition.from_arrays(manifest["partition"], arrays),
                exponents=arrays["exponents"],
                coef=arrays["coef"],
                centre=arrays["centre"],
                scale=arrays["scale"],
                s0=arrays["s0"],
                marker_ids=arrays["marker_ids"],
                selector=selector,
            )
        except (KeyError, ValueError) as e:
            raise BundleError(
                f"model arrays are missing or inconsistent ({e}); re-run softik fit"
            ) from e

    def save(self, path: str | os.PathLike[str], extra: dict[str, Any] | None = None) -> None:
        """Write the model as a deterministic ``.npz`` with ``extra`` merged into the manifest."""
        arrays, manifest = self.to_arrays()
        write_npz(path, arrays, {**(extra or {}), **manifest})

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> tuple[LocalPolyModel, dict[str, Any]]:
        """Read a model written by :meth:`save`; returns the model and its full manifest."""
        arrays, manifest = read_npz(path)
        return cls.from_arrays(arrays, manifest), manifest
