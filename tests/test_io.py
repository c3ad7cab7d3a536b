"""Atomic writes and deterministic, pickle-free npz files."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from pipeline._io import atomic_path, sha256_file
from pipeline.errors import BundleError
from pipeline.runtime._npz import read_npz, write_npz


def test_atomic_path_leaves_destination_on_error(tmp_path):
    """A failure inside atomic_path keeps the old file and leaves no temporary behind."""
    dest = tmp_path / "out.bin"
    dest.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_path(dest) as tmp:
        tmp.write_bytes(b"new")
        raise RuntimeError("boom")
    assert dest.read_bytes() == b"old"
    assert list(tmp_path.iterdir()) == [dest]


def test_npz_is_byte_identical_for_same_content(tmp_path):
    """Two writes of the same arrays and manifest give the same bytes."""
    arrays = {"b": np.arange(6.0).reshape(2, 3), "a": np.array([1, 2], dtype=np.int32)}
    write_npz(tmp_path / "1.npz", arrays, {"schema": 1})
    write_npz(tmp_path / "2.npz", dict(reversed(arrays.items())), {"schema": 1})
    assert sha256_file(tmp_path / "1.npz") == sha256_file(tmp_path / "2.npz")


def test_npz_round_trip_is_read_only(tmp_path):
    """Arrays come back equal and read-only, with the manifest."""
    write_npz(tmp_path / "m.npz", {"x": np.eye(3)}, {"schema": 7})
    arrays, manifest = read_npz(tmp_path / "m.npz")
    assert np.array_equal(arrays["x"], np.eye(3)) and not arrays["x"].flags.writeable
    assert manifest["schema"] == 7 and manifest["arrays"]["x"]["shape"] == [3, 3]


def test_npz_refuses_tampered_array(tmp_path):
    """An array whose bytes changed is refused with a checksum error."""
    path = tmp_path / "m.npz"
    write_npz(path, {"x": np.zeros(4)}, {})
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    data = bytearray(members["x.npy"])
    data[-1] ^= 0x01
    members["x.npy"] = bytes(data)
    with zipfile.ZipFile(path, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    with pytest.raises(BundleError, match="checksum mismatch"):
        read_npz(path)


def test_npz_refuses_truncated_file(tmp_path):
    """A truncated file is refused, not half-loaded."""
    path = tmp_path / "m.npz"
    write_npz(path, {"x": np.zeros(1000)}, {})
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(BundleError):
        read_npz(path)


def test_npz_refuses_object_arrays(tmp_path):
    """Object arrays (which need pickle) cannot be written."""
    with pytest.raises(BundleError, match="pickle"):
        write_npz(tmp_path / "m.npz", {"x": np.array([{"a": 1}], dtype=object)}, {})


def test_npz_refuses_pickled_member(tmp_path):
    """A member that needs pickle to load is refused even when its checksum matches."""
    import hashlib
    import io
    import json

    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    data = buf.getvalue()
    manifest = {
        "arrays": {"x": {"sha256": hashlib.sha256(data).hexdigest(), "dtype": "|O", "shape": [1]}}
    }
    path = tmp_path / "evil.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("x.npy", data)
        zf.writestr("__manifest__.json", json.dumps(manifest))
    with pytest.raises(BundleError, match="pickle"):
        read_npz(path)
