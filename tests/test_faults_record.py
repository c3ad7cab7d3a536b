"""record under faults: --force on an unfinished run, config errors, foreign --out, full disk, Ctrl-C.

The kills, line faults, dead boards and damaged segments are tests/test_record.py's.
"""

from __future__ import annotations

import errno

import pytest
from recording_rig import tiny_params, tiny_rig

import pipeline.record.segments as segments
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.errors import BoardTimeoutError, ConfigError, OutputError
from pipeline.record import record
from pipeline.rig.board import Faults
from pipeline.table import read_metadata


@pytest.fixture(scope="module")
def params(params_file):
    """Tiny plan: 3x3 grid plus 2 random samples, one 32x24 camera."""
    return tiny_params(load_params(params_file))


def _fail_segments_after(monkeypatch, n: int, error: BaseException) -> None:
    """Let ``n`` segments be written, then raise ``error`` (a full disk, a Ctrl-C)."""
    real, calls = segments.Parts.write, {"n": 0}

    def write(self, *a, **k):
        calls["n"] += 1
        if calls["n"] > n:
            raise error
        return real(self, *a, **k)

    monkeypatch.setattr(segments.Parts, "write", write)


def _kept(out):
    return len(list(out.with_name(out.name + ".parts").glob("sample-*.mcap")))


def test_force_resumes_an_unfinished_recording_of_the_same_params(params, tmp_path):
    """record --force after an interrupted run of the same params keeps its finished samples."""
    out = tmp_path / "fz.mcap"
    with pytest.raises(BoardTimeoutError):
        record(Params.of(params), out, faults=Faults(die_at=20), rig_factory=tiny_rig)
    kept = _kept(out)
    assert kept > 0
    r = record(Params.of(params), out, force=True, rig_factory=tiny_rig)
    assert r.resumed == kept and r.recorded == r.samples - kept


@pytest.mark.parametrize("cameras", [0, 9])
def test_a_bad_camera_count_is_refused_before_anything_is_created(params, tmp_path, cameras):
    """--cameras 9 or count = 0 is a ConfigError, with no parts folder left to block the fix."""
    with pytest.raises(ConfigError, match=r"\[cameras\] count must be 1 to 4"):
        record(Params.of(params), tmp_path / "c.mcap", cameras=cameras, rig_factory=tiny_rig)
    assert list(tmp_path.iterdir()) == []


def test_force_never_replaces_a_file_record_did_not_write(params, tmp_path):
    """--force replaces a finished recording, never a shape table (or any other stage's file)."""
    from faults import small_table

    table = small_table(tmp_path / "t.mcap")
    before = table.read_bytes()
    with pytest.raises(
        OutputError, match="output of softik extract; softik record does not replace"
    ):
        record(Params.of(params), table, force=True, rig_factory=tiny_rig)
    assert table.read_bytes() == before and read_metadata(table)


def test_a_full_disk_keeps_the_samples_and_says_what_the_merge_needs(params, tmp_path, monkeypatch):
    """ENOSPC mid-run: one line with the disk, the kept samples, the resume and the merge's 2x space."""
    out = tmp_path / "full.mcap"
    _fail_segments_after(monkeypatch, 3, OSError(errno.ENOSPC, "No space left on device"))
    with pytest.raises(OutputError) as info:
        record(Params.of(params), out, rig_factory=tiny_rig)
    line = str(info.value)
    assert "disk is full" in line and "twice the recording's size" in line
    assert "3 of 11 samples are kept" in line and "run the same command again" in line
    monkeypatch.undo()
    assert record(Params.of(params), out, rig_factory=tiny_rig).resumed == 3


def test_ctrl_c_says_what_was_kept(params, tmp_path, monkeypatch):
    """Ctrl-C mid-run: KeyboardInterrupt carrying "K of S samples are kept ...; run again"."""
    out = tmp_path / "int.mcap"
    _fail_segments_after(monkeypatch, 2, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt, match="2 of 11 samples are kept .* run the same command"):
        record(Params.of(params), out, rig_factory=tiny_rig)
