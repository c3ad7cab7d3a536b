"""import-csv: the original learning-cube CSV layout into a shape table."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.cli import run
from pipeline.errors import TableError
from pipeline.import_csv import import_csv, load_csv_table
from pipeline.table import read_table


def _write(path, rows):
    path.write_text("".join(",".join(str(v) for v in r) + "\n" for r in rows))
    return path


def test_shared_finger_data_imports(finger_data, tmp_path):
    """The shared finger data becomes 736 samples of 2 motors and 3 markers, s0 = row 0."""
    out = tmp_path / "finger.parquet"
    result = import_csv(finger_data / "alpha.csv", finger_data / "shapes.csv", out)
    t = read_table(out)
    raw = np.loadtxt(finger_data / "shapes.csv", delimiter=",")
    assert (result.samples, result.motors, result.markers) == (736, 2, 3)
    assert np.array_equal(t.shapes, raw) and np.array_equal(t.s0, raw[0])
    assert t.alpha.max(axis=0).tolist() == [450.0, 1500.0]
    assert t.metadata["frame"] == "camera" and t.counts.min() == 1


def test_second_import_is_up_to_date(finger_data, tmp_path, capsys):
    """Unchanged inputs leave the table untouched and say it is up to date."""
    out = tmp_path / "f.parquet"
    args = [
        "import-csv",
        "--alpha",
        str(finger_data / "alpha.csv"),
        "--shapes",
        str(finger_data / "shapes.csv"),
        "--out",
        str(out),
    ]
    assert run(args) == 0
    before = out.stat().st_mtime_ns
    assert run(args) == 0
    assert "up to date" in capsys.readouterr().out
    assert out.stat().st_mtime_ns == before


def test_index_column_is_dropped_and_mm_converted(tmp_path):
    """An alpha index column is recognised and millimetres become metres."""
    a = _write(tmp_path / "a.csv", [[0, 0, 0], [1, 10, 5], [2, 20, 5]])
    s = _write(tmp_path / "s.csv", [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    t, indexed = load_csv_table(a, s, units="mm")
    assert indexed and t.alpha.tolist() == [[0, 0], [10, 5], [20, 5]]
    assert t.shapes[1].tolist() == [0.004, 0.005, 0.006]


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ([[1, 2, 3], [4, 5], [7, 8, 9]], r"s\.csv line 2: 2 columns, but line 1 has 3"),
        ([[1, 2, 3], [4, 5, 6], [7, "x", 9]], r"s\.csv line 3 column 2: 'x' is not a number"),
        ([[1, 2, 3], ["nan", 5, 6], [7, 8, 9]], r"s\.csv line 2 column 1: 'nan' is not finite"),
        ([[1, 2, 3], [4, 5, 6]], r"has 3 rows but .*s\.csv has 2"),
        ([[1, 2, 3, 4], [4, 5, 6, 7], [7, 8, 9, 1]], "not 3 per marker"),
    ],
    ids=["bad-row", "non-numeric", "nan", "row-count", "columns"],
)
def test_bad_csv_names_file_and_line(tmp_path, rows, message):
    """Every malformed shapes file gets a TableError naming the first problem."""
    a = _write(tmp_path / "a.csv", [[0, 0], [10, 0], [20, 0]])
    s = _write(tmp_path / "s.csv", rows)
    with pytest.raises(TableError, match=message):
        import_csv(a, s, tmp_path / "out.parquet")
    assert not (tmp_path / "out.parquet").exists()


def test_bad_csv_at_the_cli_is_one_line(tmp_path, capsys):
    """The CLI turns a bad file into one error line and exit code 1."""
    a = _write(tmp_path / "a.csv", [[0, 0], [10, "?"]])
    s = _write(tmp_path / "s.csv", [[1, 2, 3], [4, 5, 6]])
    assert (
        run(
            [
                "import-csv",
                "--alpha",
                str(a),
                "--shapes",
                str(s),
                "--out",
                str(tmp_path / "o.parquet"),
            ]
        )
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a.csv line 2 column 2" in err[0]
