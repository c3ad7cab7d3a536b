"""The guarded writer every stage writes with: ownership, locks, temporaries, sets, I/O errors."""

from __future__ import annotations

import json
import os

import pytest
from faults import disk_full, fake_recording, small_model, small_table, temporaries

from pipeline.errors import OutputError
from pipeline.outputs import DAMAGED, FOREIGN, claim, owner_of, set_is_current, write_set


def test_owner_is_read_from_each_files_own_provenance(tmp_path):
    """A table says extract, a model fit, a recording-like MCAP is never anyone else's, a CSV nobody's."""
    assert owner_of(small_table(tmp_path / "t.parquet")) == "extract"
    assert owner_of(small_model(tmp_path / "m.model.npz")) == "fit"
    fake_recording(tmp_path / "r.mcap")
    assert owner_of(tmp_path / "r.mcap") == DAMAGED  # no softik.recording metadata: not replaceable
    (tmp_path / "x.csv").write_text("1,2\n")
    assert owner_of(tmp_path / "x.csv") == FOREIGN
    (tmp_path / "s.json").write_text(json.dumps({"schema": "softik.selected"}))
    assert owner_of(tmp_path / "s.json") == "validate"


def test_a_file_of_another_stage_is_refused_and_left_alone(tmp_path):
    """claim refuses a file another stage wrote, in one line naming it, and the file is unchanged."""
    table = small_table(tmp_path / "t.parquet")
    before = table.read_bytes()
    with pytest.raises(OutputError, match="output of softik extract; softik fit does not replace"):
        with claim(table, "fit"):
            pass
    assert table.read_bytes() == before


def test_a_second_writer_is_refused_naming_the_first(tmp_path):
    """While one run holds an output, a second is refused with the first one's stage and pid."""
    out = tmp_path / "t.parquet"
    with claim(out, "extract"):
        with pytest.raises(
            OutputError, match=rf"being written by softik extract \(pid {os.getpid()}"
        ):
            with claim(out, "extract"):
                pass
    with claim(out, "extract"):  # released: free again
        pass
    assert not (tmp_path / ".t.parquet.lock").exists()


def test_temporaries_a_killed_writer_left_are_removed_by_the_next_claim(tmp_path):
    """A kill at the rename leaves .NAME.XXXXXXXX.tmp; the next writer of NAME removes it (only it)."""
    (tmp_path / ".t.parquet.abcd1234.tmp").write_bytes(b"torn")
    (tmp_path / ".other.parquet.abcd1234.tmp").write_bytes(b"not ours")
    with claim(tmp_path / "t.parquet", "extract"):
        pass
    assert temporaries(tmp_path) == [".other.parquet.abcd1234.tmp"]


def test_a_folder_at_out_is_one_line(tmp_path):
    """--out naming a folder says so and what a file name would look like."""
    (tmp_path / "d.parquet").mkdir()
    with pytest.raises(OutputError, match="is a folder; --out must name a file"):
        with claim(tmp_path / "d.parquet", "extract"):
            pass


def test_full_disk_keeps_the_previous_set_and_says_so(tmp_path, monkeypatch):
    """ENOSPC while a set is written: one line (disk full, what was kept), old files intact, no temporaries."""
    a, b = tmp_path / "a.md", tmp_path / "b.csv"
    write_set("validate", tmp_path, {a: b"old a", b: b"old b"}, {"v": 1})
    disk_full(monkeypatch)
    with pytest.raises(OutputError, match=r"disk is full .* was kept as it was; free some space"):
        write_set("validate", tmp_path, {a: b"new a", b: b"new b"}, {"v": 2})
    assert (a.read_bytes(), b.read_bytes()) == (b"old a", b"old b")
    assert set_is_current("validate", tmp_path, [a, b], {"v": 1})
    assert temporaries(tmp_path) == []


def test_a_set_torn_between_its_renames_is_never_up_to_date(tmp_path, monkeypatch):
    """A kill after some members were renamed leaves a set that is not current, and still ours."""
    a, b = tmp_path / "a.md", tmp_path / "b.csv"
    write_set("validate", tmp_path, {a: b"old a", b: b"old b"}, {"v": 1})
    disk_full(monkeypatch, after=2)  # the pending manifest and a.md land, b.csv does not
    with pytest.raises(OutputError):
        write_set("validate", tmp_path, {a: b"new a", b: b"new b"}, {"v": 1})
    monkeypatch.undo()
    assert a.read_bytes() == b"new a" and b.read_bytes() == b"old b"
    assert not set_is_current("validate", tmp_path, [a, b], {"v": 1})
    write_set("validate", tmp_path, {a: b"new a", b: b"new b"}, {"v": 1})  # owned: rewritten
    assert set_is_current("validate", tmp_path, [a, b], {"v": 1})


def test_an_edited_member_makes_the_set_stale_and_a_foreign_file_is_refused(tmp_path):
    """The up-to-date check covers every member's sha256; a file no manifest lists is not replaced."""
    a = tmp_path / "a.md"
    write_set("validate", tmp_path, {a: b"a"}, {"v": 1})
    a.write_bytes(b"edited")
    assert not set_is_current("validate", tmp_path, [a], {"v": 1})
    (tmp_path / "mine.md").write_text("my notes")
    with pytest.raises(OutputError, match="a file softik did not write"):
        write_set("validate", tmp_path, {tmp_path / "mine.md": b"x"}, {"v": 1})
    assert (tmp_path / "mine.md").read_text() == "my notes"


def test_an_unwritable_folder_is_one_line_saying_what_to_do(tmp_path, monkeypatch):
    """EACCES (a folder the user may not write; root ignores chmod, so it is injected) is one line."""
    import errno

    out = tmp_path / "t.parquet"
    small_table(out)
    before = out.read_bytes()

    def refuse(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path))

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(
        OutputError, match="Permission denied; .* was kept as it was; make .* writable"
    ):
        with claim(out, "extract"):
            from pipeline.table import read_table, write_table

            write_table(out, read_table(out))
    assert out.read_bytes() == before and temporaries(tmp_path) == []
