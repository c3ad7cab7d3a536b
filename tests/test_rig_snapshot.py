"""``softik rig snapshot``: the files it writes, and its errors."""

from __future__ import annotations

import json

import cv2
import numpy as np

from pipeline.cli import run
from pipeline.rig.scene import aruco_detector


def _snapshot(params_file, alpha: str, out, *extra: str) -> int:
    """Exit code of ``softik rig snapshot --alpha ALPHA --out OUT [EXTRA…]``."""
    argv = ["--params", str(params_file), "rig", "snapshot", "--alpha", alpha, "--out", str(out)]
    return run([*argv, *extra])


def test_snapshot_writes_pngs_a_detector_can_read(tmp_path, params_file) -> None:
    """Colour, 16-bit depth, colourised depth and intrinsics are written; the finger's markers are in the PNG."""
    out = tmp_path / "snap"
    assert _snapshot(params_file, "300,0", out, "--cameras", "1") == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "cam0_color.png",
        "cam0_depth.png",
        "cam0_depth_color.png",
        "cam0_intrinsics.json",
    ]
    depth = cv2.imread(str(out / "cam0_depth.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth.shape == (480, 640)
    meta = json.loads((out / "cam0_intrinsics.json").read_text())
    assert meta["depth_scale"] == 1e-4 and meta["intrinsics"]["fx"] > 0
    z = depth[depth > 0] * meta["depth_scale"]
    assert 0.05 < np.median(z) < 0.5  # metres: the cube is 0.3 m across
    gray = cv2.cvtColor(cv2.imread(str(out / "cam0_color.png")), cv2.COLOR_BGR2GRAY)
    _, ids, _ = aruco_detector().detectMarkers(gray)
    assert {0, 1, 2, 3, 4, 5} <= set(ids.ravel().tolist())


def test_snapshot_rejects_out_of_limit_alpha(tmp_path, params_file, capsys) -> None:
    """An alpha outside the motor limits exits 1 with one error line and writes nothing."""
    out = tmp_path / "snap"
    assert _snapshot(params_file, "99999,0", out) == 1
    assert capsys.readouterr().err.startswith("error: ")
    assert not out.exists()
