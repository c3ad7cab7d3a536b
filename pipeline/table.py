"""The shape table: one shape vector per sample, stored as Parquet.

Every stage after ``extract`` (or ``import-csv``) reads this file. One row per sample:
``sample`` (int64), ``split`` (``grid`` or ``random``), ``alpha_0..alpha_{P-1}`` (float64,
motor positions in steps), then per marker ``m{id}_x``, ``m{id}_y``, ``m{id}_z`` (float64,
metres, NaN where the marker was not seen) and ``m{id}_n`` (int64, number of observations
fused into that position; 0 where unseen). The file's key-value metadata holds one JSON
document under the key ``softik`` (schema version, marker ids, frame, units, the rest shape
s0, motor limits, calibration, params and the sha256 of the source). The layout is plain
Parquet, so pandas, polars and duckdb read it as is; ``data/README.md`` documents it.

Writes are atomic and deterministic: fixed row-group size, no timestamps, canonical JSON, so
the same table always gives the same bytes. Every data page carries a CRC (Parquet's page
checksum), checked on reading, so a damaged page is a TableError rather than wrong numbers.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline._io import atomic_path, canonical_json
from pipeline.errors import TableError

__all__ = [
    "MAX_POSITION_M",
    "MAX_STEPS",
    "SCHEMA_VERSION",
    "SPLITS",
    "ShapeTable",
    "make_table",
    "rest_shape",
    "write_table",
    "read_table",
]

SCHEMA_VERSION = 1
MAX_POSITION_M = 10.0
"""Largest marker coordinate [m] softik accepts (a learning cube is well under a metre)."""
MAX_STEPS = 2.0**31
"""Largest motor position magnitude [steps] softik accepts (a 32-bit step counter)."""
SPLITS = ("grid", "random")
METADATA_KEY = b"softik"
_ROW_GROUP = 65536


@dataclass(frozen=True, eq=False)
class ShapeTable:
    """Shape vectors and motor positions of S samples, P motors and M markers.

    Attributes:
        alpha: Motor positions [steps], shape (S, P), float64, finite.
        shapes: Marker positions [m], shape (S, N) with N = 3M: x, y, z of each marker in
            ``marker_ids`` order; NaN where a marker was not seen.
        counts: Observations fused per marker and sample, shape (S, M), int64, 0 where unseen.
        split: ``"grid"`` or ``"random"`` per sample, shape (S,).
        sample: Sample numbers, shape (S,), int64, unique.
        metadata: The JSON metadata: ``schema_version``, ``marker_ids``, ``frame``, ``units``,
            ``s0`` (N floats, NaN as null), ``motor_limits`` ([[lo, hi]] per motor, steps),
            ``calibration``, ``params``, ``source`` (with its ``sha256``).
    """

    alpha: np.ndarray
    shapes: np.ndarray
    counts: np.ndarray
    split: np.ndarray
    sample: np.ndarray
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        s, p = np.shape(self.alpha) if np.ndim(self.alpha) == 2 else (-1, -1)
        if s < 0 or p < 1:
            raise TableError(
                f"alpha must have shape (S, P) with P >= 1; got {np.shape(self.alpha)}"
            )
        ids = self.metadata.get("marker_ids")
        if not isinstance(ids, list) or not ids:
            raise TableError("metadata.marker_ids must be a non-empty list of marker ids")
        m = len(ids)
        if len(set(ids)) != m:
            raise TableError(f"marker ids must be unique; got {ids}")
        if np.shape(self.shapes) != (s, 3 * m):
            raise TableError(
                f"shapes must have shape (S, 3M) = ({s}, {3 * m}); got {np.shape(self.shapes)}"
            )
        if np.shape(self.counts) != (s, m):
            raise TableError(
                f"counts must have shape (S, M) = ({s}, {m}); got {np.shape(self.counts)}"
            )
        if np.shape(self.split) != (s,) or np.shape(self.sample) != (s,):
            raise TableError(f"split and sample must have shape (S,) = ({s},)")
        if not np.all(np.isfinite(self.alpha)):
            raise TableError(
                "alpha holds NaN or infinite motor positions; every sample needs finite steps"
            )
        bad = sorted(set(np.asarray(self.split).tolist()) - set(SPLITS))
        if bad:
            raise TableError(f"split values must be one of {list(SPLITS)}; got {bad}")
        if len(np.unique(self.sample)) != s:
            raise TableError("sample numbers must be unique")
        if np.any(np.asarray(self.counts) < 0):
            raise TableError("observation counts must be >= 0")
        if self.metadata.get("schema_version") != SCHEMA_VERSION:
            raise TableError(
                f"schema_version must be {SCHEMA_VERSION}; got {self.metadata.get('schema_version')!r}"
            )
        for name in ("alpha", "shapes", "counts", "split", "sample"):
            getattr(self, name).setflags(write=False)

    @property
    def marker_ids(self) -> tuple[int, ...]:
        """Marker ids, in the order of the shape vector (3 entries each)."""
        return tuple(int(i) for i in self.metadata["marker_ids"])

    @property
    def s0(self) -> np.ndarray:
        """Rest shape [m], shape (N,): the mean shape of the α = 0 samples (NaN if never seen)."""
        return np.array([np.nan if v is None else v for v in self.metadata["s0"]], dtype=np.float64)

    @property
    def motor_limits(self) -> np.ndarray:
        """Motor limits [steps], shape (P, 2): lower and upper bound per motor."""
        return np.asarray(self.metadata["motor_limits"], dtype=np.float64).reshape(-1, 2)

    @property
    def n_samples(self) -> int:
        """Number of samples S."""
        return int(self.alpha.shape[0])

    def subset(self, rows: np.ndarray) -> ShapeTable:
        """The table restricted to ``rows`` (indices or a boolean mask), same metadata."""
        return ShapeTable(
            alpha=np.array(self.alpha[rows]),
            shapes=np.array(self.shapes[rows]),
            counts=np.array(self.counts[rows]),
            split=np.array(self.split[rows]),
            sample=np.array(self.sample[rows]),
            metadata=self.metadata,
        )


def rest_shape(alpha: np.ndarray, shapes: np.ndarray) -> np.ndarray:
    """The rest shape s0 [m], shape (N,): the NaN-mean of the samples with α = 0.

    When no sample has α = 0 exactly, the samples nearest to α = 0 are used instead.
    """
    norm = np.abs(alpha).sum(axis=1)
    rows = norm == norm.min()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=RuntimeWarning)  # an unseen marker gives NaN
        return np.nanmean(shapes[rows], axis=0)


def make_table(
    alpha: np.ndarray,
    shapes: np.ndarray,
    marker_ids: list[int],
    *,
    counts: np.ndarray | None = None,
    split: np.ndarray | None = None,
    sample: np.ndarray | None = None,
    frame: str = "cube",
    motor_limits: np.ndarray | None = None,
    calibration: Any = None,
    params: Any = None,
    source: dict[str, Any] | None = None,
) -> ShapeTable:
    """Build a :class:`ShapeTable`, filling in the metadata.

    Args:
        alpha: Motor positions [steps], shape (S, P).
        shapes: Marker positions [m], shape (S, 3M), NaN where unseen.
        marker_ids: The M marker ids, in shape-vector order.
        counts: Observations per marker, shape (S, M); default 1 where seen, 0 where not.
        split: ``grid``/``random`` per sample; default all ``grid``.
        sample: Sample numbers, shape (S,); default 0..S-1.
        frame: Coordinate frame of ``shapes`` (``cube`` or ``camera``).
        motor_limits: Motor limits [steps], shape (P, 2); default the range of ``alpha``.
        calibration: JSON-serialisable camera calibration (extract) or None.
        params: JSON-serialisable parameters of the stage that made the table.
        source: JSON-serialisable description of the source, including its ``sha256``.
    """
    alpha = np.asarray(alpha, dtype=np.float64)
    shapes = np.asarray(shapes, dtype=np.float64)
    s, m = alpha.shape[0], len(marker_ids)
    if alpha.ndim != 2 or shapes.shape != (s, 3 * m):
        raise TableError(
            f"shapes must have shape (S, 3M) = ({s}, {3 * m}) for {m} markers; got {shapes.shape}"
        )
    if counts is None:
        counts = np.isfinite(shapes.reshape(s, m, 3)).all(axis=2).astype(np.int64)
    if split is None:
        split = np.full(s, "grid")
    if sample is None:
        sample = np.arange(s, dtype=np.int64)
    if motor_limits is None:
        motor_limits = (
            np.stack([alpha.min(axis=0), alpha.max(axis=0)], axis=1)
            if s
            else np.zeros((alpha.shape[1], 2))
        )
    s0 = rest_shape(alpha, shapes) if s else np.full(3 * m, np.nan)
    metadata = {
        "schema_version": SCHEMA_VERSION,
        "marker_ids": [int(i) for i in marker_ids],
        "frame": frame,
        "units": {"alpha": "steps", "position": "m"},
        "s0": [None if not np.isfinite(v) else float(v) for v in s0],
        "motor_limits": np.asarray(motor_limits, dtype=np.float64).tolist(),
        "calibration": calibration,
        "params": params,
        "source": source,
    }
    return ShapeTable(
        alpha=alpha,
        shapes=shapes,
        counts=np.asarray(counts, dtype=np.int64),
        split=np.asarray(split, dtype=str),
        sample=np.asarray(sample, dtype=np.int64),
        metadata=metadata,
    )


def _column_names(p: int, marker_ids: tuple[int, ...]) -> list[str]:
    names = ["sample", "split"] + [f"alpha_{i}" for i in range(p)]
    for mid in marker_ids:
        names += [f"m{mid}_x", f"m{mid}_y", f"m{mid}_z", f"m{mid}_n"]
    return names


# Columns are built from their buffers: pa.array() imports pandas on its first call (to check
# for pandas objects), a quarter of a second of every extract run spent on nothing.
def _numbers(values: np.ndarray, kind: Any) -> Any:
    """A null-free Arrow column of ``kind`` (int64 or float64) holding ``values``, shape (S,)."""
    import pyarrow as pa

    data = np.ascontiguousarray(values, dtype=kind.to_pandas_dtype())
    return pa.Array.from_buffers(kind, len(data), [None, pa.py_buffer(data)])


def _strings(values: np.ndarray) -> Any:
    """A null-free Arrow string column holding ``values`` (str), shape (S,)."""
    import pyarrow as pa

    encoded = [str(v).encode("utf-8") for v in values]
    offsets = np.zeros(len(encoded) + 1, dtype=np.int32)
    np.cumsum([len(e) for e in encoded], out=offsets[1:])
    return pa.Array.from_buffers(
        pa.string(), len(encoded), [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))]
    )


def write_table(path: str | os.PathLike[str], table: ShapeTable) -> None:
    """Write ``table`` to ``path`` as Parquet, atomically and with deterministic bytes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    p, ids = table.alpha.shape[1], table.marker_ids
    cols: list[Any] = [_numbers(table.sample, pa.int64()), _strings(table.split)]
    cols += [_numbers(table.alpha[:, i], pa.float64()) for i in range(p)]
    for j in range(len(ids)):
        cols += [_numbers(table.shapes[:, 3 * j + c], pa.float64()) for c in range(3)]
        cols.append(_numbers(table.counts[:, j], pa.int64()))
    meta = {METADATA_KEY: canonical_json(table.metadata).encode("utf-8")}
    arrow = pa.Table.from_arrays(cols, names=_column_names(p, ids)).replace_schema_metadata(meta)
    with atomic_path(path) as tmp:
        pq.write_table(
            arrow, tmp, row_group_size=_ROW_GROUP, compression="zstd", write_page_checksum=True
        )


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The softik metadata of the Parquet table at ``path``, without reading its rows."""
    import pyarrow.parquet as pq

    try:
        schema = pq.read_schema(path)
    except FileNotFoundError as e:
        raise TableError(f"{path}: no such shape table; run extract or import-csv first") from e
    except (OSError, ValueError) as e:
        raise TableError(
            f"{path}: not a readable Parquet file ({e}); re-create it with extract or import-csv"
        ) from e
    raw = (schema.metadata or {}).get(METADATA_KEY)
    if raw is None:
        raise TableError(
            f"{path}: Parquet file has no softik metadata; it was not written by softik"
        )
    try:
        meta = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise TableError(
            f"{path}: softik metadata is not valid JSON ({e}); re-create the table"
        ) from e
    if not isinstance(meta, dict) or meta.get("schema_version") != SCHEMA_VERSION:
        got = meta.get("schema_version") if isinstance(meta, dict) else None
        raise TableError(
            f"{path}: shape-table schema version {got!r}; this softik reads version {SCHEMA_VERSION}"
        )
    return meta


def read_table(path: str | os.PathLike[str]) -> ShapeTable:
    """Read and check a shape table written by :func:`write_table`.

    Raises:
        TableError: The file is missing, not Parquet, lacks softik metadata, has another
            schema version, misses a column or holds values of the wrong type.
    """
    import pyarrow.parquet as pq

    meta = read_metadata(path)
    ids = meta.get("marker_ids")
    if not isinstance(ids, list) or not ids:
        raise TableError(f"{path}: metadata lists no marker ids; re-create the table")
    p = len(meta.get("motor_limits") or [])
    try:
        arrow = pq.read_table(path, page_checksum_verification=True)
    except (OSError, ValueError) as e:
        raise TableError(f"{path}: unreadable Parquet data ({e}); re-create the table") from e
    have = set(arrow.column_names)
    if p == 0:
        p = sum(1 for n in have if n.startswith("alpha_"))
    missing = [n for n in _column_names(p, tuple(ids)) if n not in have]
    if missing:
        raise TableError(
            f"{path}: missing columns {missing[:6]}; the table does not match its metadata"
        )

    def col(name: str, dtype: Any) -> np.ndarray:
        try:
            return arrow.column(name).to_numpy(zero_copy_only=False).astype(dtype)
        except (TypeError, ValueError) as e:
            raise TableError(f"{path}: column {name!r} is not {np.dtype(dtype).name} ({e})") from e

    alpha = np.stack([col(f"alpha_{i}", np.float64) for i in range(p)], axis=1)
    shapes = np.stack([col(f"m{mid}_{c}", np.float64) for mid in ids for c in "xyz"], axis=1)
    counts = np.stack([col(f"m{mid}_n", np.int64) for mid in ids], axis=1)
    try:
        return ShapeTable(
            alpha=alpha,
            shapes=shapes,
            counts=counts,
            split=col("split", str),
            sample=col("sample", np.int64),
            metadata=meta,
        )
    except TableError as e:
        raise TableError(f"{path}: {e}") from e
