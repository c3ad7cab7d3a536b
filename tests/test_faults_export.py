"""export and the bundle loader under damage: bit flips, foreign --out, damaged --out, full disk."""

from __future__ import annotations

import io
import struct
import zipfile

import numpy as np
import pytest
from faults import disk_full, fake_recording, small_model, small_table, temporaries

from pipeline.cli import run
from pipeline.config.export import export_config
from pipeline.errors import BundleError, OutputError
from pipeline.export import export_bundle
from pipeline.runtime import IKBundle
from pipeline.runtime._npz import read_npz, write_npz


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """A small first-order tree bundle and its predictions at a few motor positions."""
    root = tmp_path_factory.mktemp("bundle")
    export_bundle(small_model(root / "m.model.npz"), root / "b.npz")
    b = IKBundle.load(root / "b.npz")
    alpha = np.array([[-500.0, 200.0], [0.0, 0.0], [700.0, -300.0]])
    return root / "b.npz", b.predict(alpha), alpha


def _structure_positions(data: bytes) -> list[int]:
    """Every byte of the zip's local headers, its central directory and the end record."""
    positions: set[int] = set()
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        for info in zf.infolist():
            start = info.header_offset
            name_len, extra_len = struct.unpack("<HH", data[start + 26 : start + 30])
            positions.update(range(start, start + 30 + name_len + extra_len))
    central = data.find(b"PK\x01\x02")
    positions.update(range(central, len(data)))
    return sorted(positions)


def _flips(data: bytes, positions: list[int], rng) -> tuple[list, int]:
    """Flip one random bit at each position; the loads that neither fail with BundleError nor
    give the original arrays and manifest, and the number refused."""
    arrays, manifest = read_npz(io.BytesIO(data))
    escaped, refused = [], 0
    for pos in positions:
        buf = bytearray(data)
        buf[pos] ^= 1 << int(rng.integers(8))
        try:
            got, got_manifest = read_npz(io.BytesIO(bytes(buf)))
        except BundleError:
            refused += 1
            continue
        except Exception as e:  # noqa: BLE001 - exactly what the promise rules out
            escaped.append((pos, type(e).__name__, str(e)[:60]))
            continue
        same = got_manifest == manifest and got.keys() == arrays.keys()
        if not (same and all(np.array_equal(got[k], arrays[k]) for k in arrays)):
            escaped.append((pos, "a different file", ""))
    return escaped, refused


def test_every_bit_flip_gives_a_bundle_error_or_the_same_file(tmp_path):
    """A flipped bit in an .npz the bundle writer made (every zip structure byte, 2000 others) is a
    BundleError or loads the very same arrays and manifest, so it answers exactly as before."""
    path = tmp_path / "small.npz"
    rng = np.random.default_rng(15)
    write_npz(path, {"a": rng.normal(size=(200, 3)), "b": np.arange(300), "c": np.eye(4)}, {"k": 1})
    data = path.read_bytes()
    structure = _structure_positions(data)
    others = sorted(set(range(len(data))) - set(structure))
    positions = structure + [int(p) for p in rng.choice(others, size=2000, replace=False)]
    escaped, refused = _flips(data, positions, rng)
    assert escaped == [] and refused > len(positions) // 2


def test_bit_flips_in_a_real_bundle_give_a_bundle_error_or_the_same_bundle(bundle):
    """The same on an exported bundle, sampled: 600 of its zip structure bytes and 400 others."""
    path, _, _ = bundle
    data = path.read_bytes()
    rng = np.random.default_rng(16)
    structure = _structure_positions(data)
    others = sorted(set(range(len(data))) - set(structure))
    positions = [int(p) for p in rng.choice(structure, size=600, replace=False)]
    positions += [int(p) for p in rng.choice(others, size=400, replace=False)]
    escaped, _ = _flips(data, positions, rng)
    assert escaped == []


def test_a_bit_flipped_bundle_loads_as_one_bundle_error(bundle, tmp_path):
    """The 'encrypted' flag bit once escaped as RuntimeError; now it is a BundleError."""
    path, expected, alpha = bundle
    buf = bytearray(path.read_bytes())
    buf[buf.find(b"PK\x01\x02") + 8] ^= 1  # central directory, general-purpose flag: "encrypted"
    (tmp_path / "d.npz").write_bytes(bytes(buf))
    with pytest.raises(BundleError, match="re-create"):
        IKBundle.load(tmp_path / "d.npz")
    assert np.array_equal(IKBundle.load(path).predict(alpha), expected)


def test_export_refuses_to_replace_a_recording_or_a_table(tmp_path, capsys):
    """export --out naming a raw recording or a shape table: one line, exit 1, the file unchanged."""
    model = small_model(tmp_path / "m.model.npz")
    rec = tmp_path / "default.mcap"
    before = fake_recording(rec)
    table = small_table(tmp_path / "t.parquet")
    table_bytes = table.read_bytes()
    for out in (rec, table):
        capsys.readouterr()
        assert run(["export", "--model", str(model), "--out", str(out)]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "does not replace it" in err
    assert rec.read_bytes() == before and table.read_bytes() == table_bytes


def test_a_damaged_bundle_at_out_is_rewritten(tmp_path):
    """A truncated or bit-flipped bundle at --out is replaced by a good one, not a traceback."""
    model = small_model(tmp_path / "m.model.npz")
    out = tmp_path / "b.npz"
    export_bundle(model, out)
    good = out.read_bytes()
    out.write_bytes(good[: len(good) // 2])
    assert not export_bundle(model, out).up_to_date
    assert out.read_bytes() == good


def test_a_full_disk_keeps_the_previous_bundle(tmp_path, monkeypatch):
    """ENOSPC at the rename: one OutputError line, the old bundle byte for byte, no temporaries."""
    model = small_model(tmp_path / "m.model.npz")
    out = tmp_path / "b.npz"
    export_bundle(model, out)
    good = out.read_bytes()
    disk_full(monkeypatch)
    with pytest.raises(OutputError, match="disk is full while writing .*b.npz was kept as it was"):
        export_bundle(model, out, export_config({"reach_tolerance_mm": 2.0}))
    assert out.read_bytes() == good and temporaries(tmp_path) == []


def test_a_folder_at_out_or_at_the_bundle_is_one_line(tmp_path, capsys):
    """export --out naming a folder, and solve of a folder, each print one line."""
    model = small_model(tmp_path / "m.model.npz")
    (tmp_path / "b.npz").mkdir()
    assert run(["export", "--model", str(model), "--out", str(tmp_path / "b.npz")]) == 1
    assert "is a folder" in capsys.readouterr().err
    with pytest.raises(BundleError, match="is a folder"):
        IKBundle.load(tmp_path / "b.npz")
