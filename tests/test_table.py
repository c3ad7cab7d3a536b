"""The Parquet shape table: round trip, determinism, readers, bad files."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import TableError
from pipeline.table import make_table, read_table, write_table


def _table(seed: int = 0):
    rng = np.random.default_rng(seed)
    alpha = rng.integers(0, 100, (12, 2)).astype(float)
    alpha[0] = 0.0
    shapes = rng.normal(size=(12, 9))
    shapes[3, 3:6] = np.nan
    return make_table(
        alpha, shapes, [4, 7, 9], frame="cube", params={"k": 1}, source={"sha256": "0" * 64}
    )


def test_round_trip_preserves_every_value(tmp_path):
    """A written table reads back with equal arrays, NaN included, and equal metadata."""
    t = _table()
    write_table(tmp_path / "t.parquet", t)
    r = read_table(tmp_path / "t.parquet")
    assert np.array_equal(r.alpha, t.alpha)
    assert np.array_equal(r.shapes, t.shapes, equal_nan=True)
    assert np.array_equal(r.counts, t.counts)
    assert r.counts[3].tolist() == [1, 0, 1]
    assert r.split.tolist() == t.split.tolist() and r.sample.tolist() == t.sample.tolist()
    assert r.metadata == t.metadata and r.marker_ids == (4, 7, 9)
    assert np.allclose(r.s0, t.shapes[0])


def test_same_table_gives_same_bytes(tmp_path):
    """Writing the same table twice gives byte-identical files."""
    write_table(tmp_path / "a.parquet", _table())
    write_table(tmp_path / "b.parquet", _table())
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()


def test_pandas_reads_the_table_as_is(tmp_path):
    """pandas reads the documented columns with their documented types."""
    pd = pytest.importorskip("pandas")
    write_table(tmp_path / "t.parquet", _table())
    df = pd.read_parquet(tmp_path / "t.parquet")
    assert list(df.columns[:4]) == ["sample", "split", "alpha_0", "alpha_1"]
    assert list(df.columns[4:8]) == ["m4_x", "m4_y", "m4_z", "m4_n"]
    assert df["m7_x"].isna().sum() == 1 and df["m4_n"].dtype == np.int64


def test_rest_shape_comes_from_alpha_zero_samples():
    """s0 is the mean of the α = 0 samples."""
    alpha = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 0.0]])
    shapes = np.array([[1.0, 2, 3], [9, 9, 9], [3.0, 4, 5]])
    assert make_table(alpha, shapes, [0]).s0.tolist() == [2.0, 3.0, 4.0]


def test_non_softik_parquet_is_refused(tmp_path):
    """A Parquet file without softik metadata gets a TableError."""
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"a": [1, 2]}), tmp_path / "x.parquet")
    with pytest.raises(TableError, match="no softik metadata"):
        read_table(tmp_path / "x.parquet")


def test_garbage_and_missing_files_are_refused(tmp_path):
    """A file that is not Parquet, or no file, gets a TableError."""
    (tmp_path / "g.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(TableError, match="not a readable Parquet"):
        read_table(tmp_path / "g.parquet")
    with pytest.raises(TableError, match="no such shape table"):
        read_table(tmp_path / "none.parquet")


def test_inconsistent_arrays_are_refused():
    """Shapes without 3 columns per marker, or NaN motor positions, are refused."""
    with pytest.raises(TableError, match="3M"):
        make_table(np.zeros((3, 2)), np.zeros((3, 8)), [0, 1, 2])
    with pytest.raises(TableError, match="alpha holds NaN"):
        make_table(np.full((3, 2), np.nan), np.zeros((3, 3)), [0])
