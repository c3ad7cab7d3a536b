"""validate under faults: its four outputs as one set, torn sets, the default selection, make."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time

import pytest
from faults import disk_full, small_table, temporaries

from pipeline.errors import OutputError
from pipeline.validate import StudyConfig, validate_file


def _study(orders=(1, 2)):
    return StudyConfig(
        folds=2, orders=orders, partitions=("grid",), regions=(1,), ik_samples_iterative=1
    )


def test_a_set_torn_by_a_failure_is_not_up_to_date(tmp_path, monkeypatch):
    """A run that dies between its writes leaves a set that the old params do not call current."""
    table = small_table(tmp_path / "t.parquet")
    out, sel = tmp_path / "rep", tmp_path / "sel.json"
    validate_file(table, out, _study(), selected=sel, workers=1)
    first = sel.read_bytes()
    disk_full(monkeypatch, after=3)  # pending manifest, cv.csv and fig5.png land; report.md fails
    with pytest.raises(OutputError, match="disk is full"):
        validate_file(table, out, _study((1,)), selected=sel, workers=1)
    monkeypatch.undo()
    assert temporaries(out) == []
    again = validate_file(table, out, _study(), selected=sel, workers=1)
    assert not again.up_to_date and sel.read_bytes() == first
    assert validate_file(table, out, _study(), selected=sel, workers=1).up_to_date


def test_an_edited_or_missing_output_makes_validate_run_again(tmp_path):
    """The up-to-date check covers all four files, not only the selection."""
    table = small_table(tmp_path / "t.parquet")
    out, sel = tmp_path / "rep", tmp_path / "sel.json"
    validate_file(table, out, _study(), selected=sel, workers=1)
    (out / "fig5.png").unlink()
    assert not validate_file(table, out, _study(), selected=sel, workers=1).up_to_date
    (out / "cv.csv").write_text("edited\n")
    assert not validate_file(table, out, _study(), selected=sel, workers=1).up_to_date


def test_the_default_selection_follows_the_table(tmp_path, monkeypatch):
    """validate other.parquet writes models/other.selected.json, never the default models/selected.json."""
    monkeypatch.chdir(tmp_path)
    table = small_table(tmp_path / "other.parquet")
    result = validate_file(table, tmp_path / "reports" / "other", _study((1,)), workers=1)
    assert result.selected == tmp_path / "models" / "other.selected.json" or str(
        result.selected
    ) == os.path.join("models", "other.selected.json")
    assert (tmp_path / "models" / "other.selected.json").is_file()
    assert not (tmp_path / "models" / "selected.json").exists()
    doc = json.loads((tmp_path / "models" / "other.selected.json").read_text())
    assert doc["table"].endswith("other.parquet")


def test_a_foreign_report_md_is_not_replaced(tmp_path):
    """A report.md that validate did not write (no manifest lists it) is refused, untouched."""
    table = small_table(tmp_path / "t.parquet")
    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.md").write_text("my notes\n")
    with pytest.raises(OutputError, match="report.md is a file softik did not write"):
        validate_file(table, out, _study((1,)), selected=tmp_path / "s.json", workers=1)
    assert (out / "report.md").read_text() == "my notes\n"


@pytest.fixture
def make_tree(tmp_path, repo_root):
    """A copy of the Makefile where only validate is out of date (its table is newer)."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    shutil.copy(repo_root / "Makefile", tmp_path / "Makefile")
    for mk in repo_root.glob("*/*.mk"):  # what the Makefile includes
        (tmp_path / mk.parent.name).mkdir(exist_ok=True)
        shutil.copy(mk, tmp_path / mk.parent.name / mk.name)
    oldest_first = ("pyproject.toml", ".venv/.installed", "params.toml", "data/raw/default.mcap",
                    "reports/default/report.md", "models/selected.json", "data/shapes/default.parquet")  # fmt: skip
    past = time.time() - 100
    for age, name in enumerate(oldest_first):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("complete\n")
        os.utime(tmp_path / name, (past + age, past + age))
    return tmp_path


def test_make_keeps_validates_outputs_when_validate_fails(make_tree):
    """A failing validate that touched its outputs does not make make delete them (no .DELETE_ON_ERROR)."""
    fake = "sh -c 'touch reports/default/report.md models/selected.json; exit 1' --"
    r = subprocess.run(["make", "reports/default/report.md", f"SOFTIK={fake}"], cwd=make_tree,
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode != 0 and r.stdout.count("-- ") == 1 and "-- validate" in r.stdout
    assert (make_tree / "reports/default/report.md").read_text() == "complete\n"
    assert (make_tree / "models/selected.json").read_text() == "complete\n"


def test_make_keeps_validates_outputs_on_ctrl_c(make_tree):
    """Ctrl-C during validate leaves its outputs in place (they are .PRECIOUS)."""
    fake = "sh -c 'touch reports/default/report.md models/selected.json; sleep 30' --"
    proc = subprocess.Popen(["make", "reports/default/report.md", f"SOFTIK={fake}"], cwd=make_tree,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 20
    report = make_tree / "reports/default/report.md"
    while report.stat().st_mtime < time.time() - 50 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert report.stat().st_mtime > time.time() - 50  # validate ran and replaced its outputs
    time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=20)
    assert report.is_file() and (make_tree / "models/selected.json").is_file()
