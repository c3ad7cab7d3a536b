"""The three-tendon finger of params-three.toml: every marker seen over the whole motor box.

The recording is made by ``softik record`` and read by ``softik extract``: the renderer, the
JPEG/PNG frames, ArUco detection, depth and fusion are those of ``make three``. The simulator
(ground truth, which tests may use) says where each marker really is.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pipeline.cli import run
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.table import read_table

INTERIOR = 24
"""Random interior samples besides the 27 corners, edge midpoints, face centres and centre."""


@pytest.fixture(scope="module")
def three(repo_root):
    """params-three.toml, parsed, and its path."""
    path = repo_root / "params-three.toml"
    return path, load_params(path)


@pytest.fixture(scope="module")
def box_table(three, tmp_path_factory):
    """A recording of the 3 x 3 x 3 box grid and random interior points, and its shape table."""
    from pipeline.record.recorder import record

    path, params = three
    folder = tmp_path_factory.mktemp("three")
    params = {**params, "record": {**params["record"], "plan": "grid"}}
    params["record"].pop("budget", None)
    record(Params.of(params), folder / "box.mcap", grid=3, random=INTERIOR, quiet=True)
    out = folder / "box.parquet"
    code = run(["--params", str(path), "extract", str(folder / "box.mcap"), "--out", str(out)])
    assert code == 0
    return read_table(out)


def test_the_box_grid_covers_corners_edges_and_faces(three, box_table):
    """The recorded plan holds all 8 corners, 12 edge midpoints, 6 face centres and the centre."""
    _, params = three
    lo = np.array(params["rig"]["motors"]["min_steps"], dtype=float)
    hi = np.array(params["rig"]["motors"]["max_steps"], dtype=float)
    want = {tuple(lo + (hi - lo) * np.array(t)) for t in itertools.product((0, 0.5, 1), repeat=3)}
    have = {tuple(a) for a in box_table.alpha}
    assert want <= have
    assert box_table.n_samples == 27 + INTERIOR


def test_no_marker_goes_unseen_over_the_motor_box(box_table):
    """Every marker of every sample is detected and fused from at least one camera."""
    ids = box_table.marker_ids
    missing = [
        (a.astype(int).tolist(), [ids[j] for j in np.flatnonzero(c == 0)])
        for a, c in zip(box_table.alpha, box_table.counts, strict=True)
        if (c == 0).any()
    ]
    assert list(ids) == list(range(12))
    assert missing == []


def test_every_marker_lies_where_the_simulator_puts_it(three, box_table):
    """Each extracted marker is within 1 mm of the simulator's (median under 0.2 mm)."""
    from pipeline.rig.finger import load_finger

    finger = load_finger(Params.of(three[1]).rig)
    ids = box_table.marker_ids
    truth = np.array([[finger.solve(a).marker(i).center for i in ids] for a in box_table.alpha])
    err = np.linalg.norm(box_table.shapes.reshape(truth.shape) - truth, axis=2)
    assert np.median(err) < 2e-4 and err.max() < 1e-3


def test_every_camera_sees_enough_reference_markers(three, box_table):
    """Each of the four cameras is registered from min_reference_markers or more detected ones."""
    from pipeline.rig.camera_setup import load_cameras

    _, params = three
    need = params["cameras"]["min_reference_markers"]
    cameras = box_table.metadata["calibration"]["cameras"]
    assert need >= 3 and len(cameras) == 4
    for reg, cam in zip(cameras, load_cameras(Params.of(params).cameras), strict=True):
        assert len(reg["marker_ids"]) >= need
        assert np.linalg.norm(np.array(reg["position_m"]) - cam.pose.position) < 1e-3


def test_each_camera_is_needed(three, box_table):
    """Leaving out any one camera leaves some marker unseen somewhere in the box (simulator truth)."""
    from pipeline.rig.camera_setup import load_cameras, show_finger
    from pipeline.rig.finger import load_finger

    _, params = three
    cameras, finger = load_cameras(Params.of(params).cameras), load_finger(Params.of(params).rig)
    only = [set() for _ in cameras]  # (sample, marker) pairs each camera alone sees
    for k, a in enumerate(box_table.alpha):
        state = finger.solve(a)
        show_finger(cameras, state)
        seen = [set(c.visible_marker_ids(state.markers)) for c in cameras]
        for i, s in enumerate(seen):
            others = set().union(*(seen[:i] + seen[i + 1 :]))
            only[i] |= {(k, m) for m in s - others}
    assert all(only), [len(o) for o in only]
