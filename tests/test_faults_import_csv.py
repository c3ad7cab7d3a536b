"""import-csv under bad values: coordinates and motor positions no learning cube produces."""

from __future__ import annotations

import pytest

from pipeline.errors import TableError
from pipeline.import_csv import import_csv


def _pair(tmp_path, alpha_rows, shape_rows):
    a, s = tmp_path / "alpha.csv", tmp_path / "shapes.csv"
    a.write_text("".join(",".join(map(str, r)) + "\n" for r in alpha_rows))
    s.write_text("".join(",".join(map(str, r)) + "\n" for r in shape_rows))
    return a, s


ALPHA = [[0, 0], [100, 0], [0, 100]]
SHAPES = [[0.0, 0.0, 0.1], [0.01, 0.0, 0.1], [0.0, 0.01, 0.1]]


def test_a_coordinate_beyond_ten_metres_is_refused_with_line_and_column(tmp_path):
    """1e300 in the shapes file is refused naming its line and column; no table is written."""
    shapes = [row[:] for row in SHAPES]
    shapes[2][1] = 1e300
    a, s = _pair(tmp_path, ALPHA, shapes)
    with pytest.raises(TableError, match=r"shapes.csv line 3 column 2: 1e\+300 is beyond ±10 m"):
        import_csv(a, s, tmp_path / "t.parquet")
    assert not (tmp_path / "t.parquet").exists()


def test_the_bound_is_in_the_files_units(tmp_path):
    """With --units mm the bound is 10000 mm: 9000 mm is accepted, 20000 mm refused."""
    a, s = _pair(tmp_path, ALPHA, [[0, 0, 100], [10, 0, 9000], [0, 10, 100]])
    assert import_csv(a, s, tmp_path / "ok.parquet", units="mm").samples == 3
    a, s = _pair(tmp_path, ALPHA, [[0, 0, 100], [10, 0, 20000], [0, 10, 100]])
    with pytest.raises(TableError, match=r"line 2 column 3: 20000 is beyond ±10000 mm"):
        import_csv(a, s, tmp_path / "t.parquet", units="mm")


def test_a_motor_position_beyond_two_to_the_31_steps_is_refused(tmp_path):
    """A motor position beyond ±2^31 steps is refused naming its line and column."""
    a, s = _pair(tmp_path, [[0, 0], [100, -3e9], [0, 100]], SHAPES)
    with pytest.raises(
        TableError, match=r"alpha.csv line 2 column 2: -3000000000.0 is beyond ±2147483648 steps"
    ):
        import_csv(a, s, tmp_path / "t.parquet")
