"""C source of the exact IK solver of a first-order box bundle: ``softik_ik.h`` + ``softik_ik.c``.

:func:`c_solver_source` reads a bundle's arrays (the ``.npz`` of ``softik export``, through
:func:`~pipeline.runtime._npz.read_npz` and :class:`~pipeline.runtime.model.LocalPolyModel`)
and fills the templates ``softik_ik.h.in`` and ``softik_ik.c.in`` beside this module: each
region's affine model, stored about an anchor as s = J_r (α − a_r) + d_r + s_ref [m] (α in
steps; :class:`SolverTables`), its box, and the partition's lookup tables (the split tree or
the grid edges) become ``const`` arrays. The solver itself (branch and bound over regions,
least squares by Householder QR, the P = 2 closed form, face enumeration for any P) is
described at the top of ``softik_ik.c.in``.

Reals are printed with ``repr``, the shortest decimal that reads back as the same double, so
the double build holds the bundle's Jacobians and boxes bit for bit, and the offsets d_r to
the rounding of one double subtraction. Only first-order bundles on box partitions (``grid``,
``tree``) are exact as linear box QPs; others are refused with a
:class:`~pipeline.errors.CSolverError`. The two files carry one ``SOFTIK_SOURCE_ID``, and the
``.c`` refuses to compile with a header of another export.

numpy and the standard library only.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline._io import sha256_file
from pipeline.errors import BundleError, CSolverError
from pipeline.runtime._npz import read_npz
from pipeline.runtime.model import LocalPolyModel
from pipeline.runtime.partition import BOX_PARTITIONS

__all__ = [
    "HEADER",
    "SOURCE",
    "MAX_MOTORS",
    "CSource",
    "SolverTables",
    "c_solver_source",
    "solver_tables",
]

HEADER = "softik_ik.h"
SOURCE = "softik_ik.c"
MAX_MOTORS = 8
"""Largest P exported: the face enumeration visits up to 3^P faces per region it enters."""

_TEMPLATES = Path(__file__).resolve().parent
_INT16_MAX = 32767


@dataclass(frozen=True)
class CSource:
    """The generated pair of files.

    Attributes:
        header: Text of ``softik_ik.h``.
        source: Text of ``softik_ik.c``.
        source_id: The id both files carry (8 hex digits).
        n_motors: P.  n_shape: N.  n_regions: R.
    """

    header: str
    source: str
    source_id: str
    n_motors: int
    n_shape: int
    n_regions: int


def _real(x: float) -> str:
    text = repr(float(x))
    return text if any(ch in text for ch in ".en") else text + ".0"


def _array(a: np.ndarray, fmt=_real, per_line: int = 6, indent: int = 4) -> str:
    """A C initialiser for a (nested) array, innermost rows wrapped at ``per_line`` numbers."""
    a = np.asarray(a)
    if a.ndim == 1:
        items = [fmt(v) for v in a.tolist()]
        if len(items) <= per_line:
            return "{" + ", ".join(items) + "}"
        pad = " " * indent
        lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
        return "{\n" + ",\n".join(pad + ln for ln in lines) + "\n" + " " * (indent - 4) + "}"
    inner = [_array(row, fmt, per_line, indent + 4) for row in a]
    pad = " " * indent
    return "{\n" + ",\n".join(pad + x for x in inner) + "\n" + " " * (indent - 4) + "}"


def _int_table(name: str, values: np.ndarray, what: str) -> str:
    v = np.asarray(values, dtype=np.int64)
    if v.size and (v.max() > _INT16_MAX or v.min() < -_INT16_MAX):
        raise CSolverError(f"{what} does not fit 16-bit tables; export a bundle with fewer regions")
    return f"static const int16_t {name}[{v.size}] SOFTIK_ROM_ = {_array(v, str, 16)};\n"


def _partition_tables(model: LocalPolyModel) -> str:
    part = model.partition
    if part.kind == "tree":
        return (
            "/* The partition's split tree: node i tests alpha[feature[i]] <= threshold[i]\n"
            " * [steps]; left/right -1 at leaves, region -1 at inner nodes. */\n"
            + _int_table("softik_tree_feature_", part.tree_feature, "the split tree")
            + f"static const softik_real softik_tree_threshold_[{part.tree_threshold.size}] "
            f"SOFTIK_ROM_ = {_array(part.tree_threshold)};\n"
            + _int_table("softik_tree_left_", part.tree_left, "the split tree")
            + _int_table("softik_tree_right_", part.tree_right, "the split tree")
            + _int_table("softik_tree_region_", part.tree_region, "the split tree")
        )
    width = part.grid_edges.shape[1]
    return (
        "/* The grid: motor p has bins[p] bins with edges edges[p][0..bins[p]] [steps]. */\n"
        + _int_table("softik_grid_bins_", part.grid_shape, "the grid")
        + f"static const softik_real softik_grid_edges_[SOFTIK_P][{width}] SOFTIK_ROM_ = "
        f"{_array(part.grid_edges)};\n"
    )


@dataclass(frozen=True, eq=False)
class SolverTables:
    """The model as the C solver stores it: s_r(α) = J_r (α − a_r) + d_r + s_ref.

    Stored about an anchor and a reference shape so that the numbers the solver's arithmetic
    meets are small (see the top of ``softik_ik.c.in``). The anchors and the reference shape
    are floats (float32 values), so the single-precision build holds them exactly too.

    Attributes:
        J: Region Jacobians [m/step], shape (R, N, P) (the bundle's).
        anchor: a_r, each box's centre rounded to float32 [steps], shape (R, P).
        d: d_r = J_r a_r + c_r − s_ref [m], shape (R, N), computed in double.
        ref: s_ref, the mean of the anchors' shapes rounded to float32 [m], shape (N,).
        lo: Lower corners of the boxes [steps], shape (R, P).
        hi: Upper corners [steps], shape (R, P).
    """

    J: np.ndarray
    anchor: np.ndarray
    d: np.ndarray
    ref: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def of(cls, J: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> SolverTables:
        """From the affine terms s = J_r α + c_r [m] (α in steps) and the boxes [steps]."""
        anchor = (0.5 * (lo + hi)).astype(np.float32).astype(np.float64)  # (R, P)
        centre = np.einsum("rnp,rp->rn", J, anchor) + c  # (R, N)
        ref = centre.mean(axis=0).astype(np.float32).astype(np.float64)  # (N,)
        return cls(J, anchor, centre - ref, ref, lo, hi)

    def rounded(self) -> SolverTables:
        """The tables of the single-precision build: every number rounded to float32."""
        f = [
            np.asarray(a, dtype=np.float32).astype(np.float64)
            for a in (self.J, self.anchor, self.d, self.ref, self.lo, self.hi)
        ]
        return SolverTables(*f)

    def affine(self) -> tuple[np.ndarray, np.ndarray]:
        """(J_r (R, N, P) [m/step], c_r (R, N) [m]) with s = J_r α + c_r, in double."""
        c = self.d + self.ref - np.einsum("rnp,rp->rn", self.J, self.anchor)
        return self.J, c


def _unit_tables(t: SolverTables) -> tuple[np.ndarray, np.ndarray, bool]:
    """Tables of the unit-weight lower bounds (see ``softik_unit_bounds_`` in the template).

    Returns:
        Q_rᵀ, shape (R, P, N); Q_rᵀd_r then |d_r|², shape (R, P + 1); and whether every J_r
        has full column rank (else the bounds are left out).
    """
    r, n, p = t.J.shape
    q, tri = np.linalg.qr(t.J)  # (R, N, P), (R, P, P)
    diag = np.abs(np.diagonal(tri, axis1=1, axis2=2))  # (R, P)
    full_rank = bool(n >= p and np.all(diag > 1e-10 * diag.max(axis=1, keepdims=True)))
    d = np.concatenate([np.einsum("rnp,rn->rp", q, t.d), (t.d * t.d).sum(axis=1)[:, None]], 1)
    return np.swapaxes(q, 1, 2), d, full_rank


def _check_exportable(model: LocalPolyModel, path: object) -> None:
    p = model.partition.n_motors
    if model.order != 1:
        raise CSolverError(
            f"{path}: the C solver is exact only for first-order bundles; this one has order "
            f"{model.order} (export a model fitted with --order 1)"
        )
    if model.partition.kind not in BOX_PARTITIONS:
        raise CSolverError(
            f"{path}: the C solver needs box regions (grid or tree); this bundle's partition is "
            f"{model.partition.kind!r} (fit with --partition tree or grid)"
        )
    if not 1 <= p <= MAX_MOTORS:
        raise CSolverError(
            f"{path}: the C solver handles 1 to {MAX_MOTORS} motors; this bundle has {p}"
        )
    if model.n_regions > _INT16_MAX:
        raise CSolverError(f"{path}: {model.n_regions} regions do not fit 16-bit region tables")


def _avr_table_bytes(model: LocalPolyModel, t: SolverTables) -> int:
    """Bytes of the tables in AVR flash: 4-byte reals and 2-byte ints (no unit-weight tables)."""
    part = model.partition
    reals = t.J.size + t.anchor.size + t.d.size + t.ref.size + t.lo.size + t.hi.size
    reals += 2 * t.lo.shape[1]  # the motor limits
    if part.kind == "tree":
        reals += part.tree_threshold.size
        ints = part.tree_feature.size + part.tree_left.size + part.tree_right.size
        ints += part.tree_region.size
    else:
        reals += part.grid_edges.size
        ints = part.grid_shape.size
    return 4 * reals + 2 * ints


def solver_tables(model: LocalPolyModel) -> SolverTables:
    """The tables the C solver of a first-order box model stores (see :class:`SolverTables`)."""
    J, c = model.first_order_terms()  # (R, N, P) [m/step], (R, N) [m]
    boxes = model.partition.boxes
    return SolverTables.of(J, c, boxes[..., 0], boxes[..., 1])


def c_solver_source(bundle: str | os.PathLike[str]) -> CSource:
    """Generate the C solver of an IK bundle.

    Args:
        bundle: An ``.npz`` written by ``softik export``.

    Returns:
        The header and source texts.

    Raises:
        BundleError: The bundle is missing, tampered or not an IK bundle.
        CSolverError: The bundle is not first order on box regions, or has too many motors.
    """
    path = Path(bundle)
    arrays, manifest = read_npz(path)
    if manifest.get("schema") != "softik.ik_bundle" or not isinstance(manifest.get("model"), dict):
        raise BundleError(f"{path}: not an IK bundle; create one with softik export")
    model = LocalPolyModel.from_arrays(arrays, manifest["model"])
    _check_exportable(model, path)
    tables = solver_tables(model)
    r, n, p = tables.J.shape
    markers = [int(m) for m in model.marker_ids]
    unit_q, unit_d, full_rank = _unit_tables(tables)
    fields = {
        "BUNDLE_NAME": path.name,
        "BUNDLE_SHA256": sha256_file(path),
        "KIND": model.partition.kind,
        "KIND_UPPER": model.partition.kind.upper(),
        "P": str(p),
        "N": str(n),
        "R": str(r),
        "MARKERS": str(len(markers)),
        "MARKER_LIST": ", ".join(str(m) for m in markers),
        "LOWER": ", ".join(_real(v) for v in model.lower),
        "UPPER": ", ".join(_real(v) for v in model.upper),
        "TOLERANCE_MM": _real(float(manifest.get("reach_tolerance_mm", 1.0))),
        "FACES": str(3**p),
        "J": _array(tables.J),
        "ANCHOR": _array(tables.anchor),
        "D": _array(tables.d),
        "REF": _array(tables.ref),
        "LO": _array(tables.lo),
        "HI": _array(tables.hi),
        "PARTITION_TABLES": _partition_tables(model),
        "AVR_TABLE_BYTES": str(_avr_table_bytes(model, tables)),
        "UNIT_RANK": "1" if full_rank else "0",
        "UNIT_Q": _array(unit_q),
        "UNIT_D": _array(unit_d),
    }
    header = _fill((_TEMPLATES / f"{HEADER}.in").read_text(encoding="utf-8"), fields)
    source = _fill((_TEMPLATES / f"{SOURCE}.in").read_text(encoding="utf-8"), fields)
    source_id = hashlib.sha256((header + "\0" + source).encode("utf-8")).hexdigest()[:8]
    literal = f"0x{source_id}UL"
    return CSource(
        header.replace("@SOURCE_ID@", literal),
        source.replace("@SOURCE_ID@", literal),
        source_id,
        p,
        n,
        r,
    )


def _fill(template: str, fields: dict[str, str]) -> str:
    for key, value in fields.items():
        template = template.replace(f"@{key}@", value)
    return template
