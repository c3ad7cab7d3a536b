"""fit under faults: foreign --out, a damaged model at --out, a concurrent fit, a full disk."""

from __future__ import annotations

import pytest
from faults import disk_full, fake_recording, small_table, temporaries

from pipeline.cli import run
from pipeline.errors import OutputError
from pipeline.models import FitConfig
from pipeline.models.artifact import fit_file
from pipeline.outputs import claim

CONFIG = FitConfig(order=1, partition="tree", regions=4)


def test_fit_refuses_to_replace_a_recording_or_its_own_table(tmp_path, capsys):
    """fit --out naming a recording or the input table: one line, exit 1, nothing changed."""
    table = small_table(tmp_path / "t.parquet")
    rec = tmp_path / "r.mcap"
    before = (fake_recording(rec), table.read_bytes())
    for out in (rec, table):
        capsys.readouterr()
        argv = ["fit", str(table), "--order", "1", "--partition", "tree", "--regions", "4"]
        assert run([*argv, "--out", str(out)]) == 1
        assert "does not replace it" in capsys.readouterr().err
    assert (rec.read_bytes(), table.read_bytes()) == before


def test_a_damaged_model_at_out_is_rewritten(tmp_path):
    """A truncated model file at --out is refitted, not a traceback in the up-to-date check."""
    table = small_table(tmp_path / "t.parquet")
    out = tmp_path / "m.model.npz"
    fit_file(table, out, CONFIG)
    good = out.read_bytes()
    out.write_bytes(good[:100])
    assert not fit_file(table, out, CONFIG).up_to_date
    assert out.read_bytes() == good and fit_file(table, out, CONFIG).up_to_date


def test_a_second_fit_into_the_same_out_is_refused(tmp_path):
    """While a fit holds its --out, another is refused in one line naming the first."""
    table = small_table(tmp_path / "t.parquet")
    out = tmp_path / "m.model.npz"
    with claim(out, "fit"), pytest.raises(OutputError, match="being written by softik fit"):
        fit_file(table, out, CONFIG)
    assert not out.exists()


def test_a_full_disk_leaves_no_model_and_no_temporaries(tmp_path, monkeypatch):
    """ENOSPC: one line saying nothing was written; no .tmp left behind."""
    table = small_table(tmp_path / "t.parquet")
    disk_full(monkeypatch)
    with pytest.raises(OutputError, match="disk is full .*nothing was written"):
        fit_file(table, tmp_path / "m.model.npz", CONFIG)
    assert temporaries(tmp_path) == [] and not (tmp_path / "m.model.npz").exists()
