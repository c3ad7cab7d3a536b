"""Homing from the images: taut points against the instance's truth, counters from home, resume checks."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.errors import RecordingError
from pipeline.record import record
from pipeline.record.config import RecordConfig
from pipeline.record.homing import Homing, check_rehomed, home
from pipeline.record.rig import open_rig
from pipeline.recording import read_metadata
from pipeline.rig.board import VirtualBoard, open_board
from pipeline.rig.finger import load_finger


@pytest.fixture(scope="module")
def params(params_file):
    """The checkout's params with one camera (homing needs one view of the markers)."""
    p = load_params(params_file)
    return {**p, "cameras": {**p["cameras"], "count": 1}}


@pytest.fixture(scope="module")
def homed(params):
    """The virtual rig homed once: (homing, board counters after it, physical positions)."""
    rig = open_rig(Params.of(params))
    try:
        markers = params["rig"]["markers"]
        found = home(
            rig, RecordConfig(), markers["ids"], markers["dictionary"], 1
        )  # as a 1-sample plan
        counters = rig.board.wait_settled()
        physical = rig.virtual_board.physical_positions()
    finally:
        rig.close()
    return found, counters, physical


def test_homing_finds_every_taut_point_within_five_steps(params, homed):
    """Homing from the images lands within 5 steps of the instance's true taut points."""
    found, _, _ = homed
    truth = load_finger(Params.of(params).rig).ground_truth.taut_steps()
    assert np.all(truth > 0)  # the instance starts slack: there is something to find
    assert np.all(np.abs(found.offsets - truth) <= 5), (found.offsets, truth)
    assert 2 < found.looks < 40


def test_after_homing_the_counters_read_zero_at_the_taut_points(homed):
    """The board's counters read 0 where the motors stand, which is the found taut points."""
    found, counters, physical = homed
    np.testing.assert_array_equal(counters, 0)
    np.testing.assert_array_equal(physical, found.offsets)


def test_a_recording_stores_its_taut_points_and_counts_from_them(params, homed, tmp_path):
    """The metadata holds homing's offsets (power-on steps); the samples' positions count from home."""
    p = {**params, "record": {**params["record"], "grid": 1, "random": 0}}
    record(Params.of(p), tmp_path / "r.mcap")
    meta = read_metadata(tmp_path / "r.mcap")
    np.testing.assert_array_equal(meta["home"]["offsets"], homed[0].offsets)  # seeded frames
    assert meta["record"]["home"] is True


def test_resumed_recording_refuses_taut_points_that_moved(tmp_path):
    """A re-homed taut point more than 5 steps from the stored one is refused in one line; 5 is fine."""
    before = Homing(np.array([140, 30]), 12).to_json()
    check_rehomed(before, Homing(np.array([145, 25]), 12), 5, "x.mcap.parts")
    with pytest.raises(RecordingError, match=r"more than 5 steps apart") as e:
        check_rehomed(before, Homing(np.array([146, 30]), 12), 5, "x.mcap.parts")
    assert "\n" not in str(e.value) and "[146, 30]" in str(e.value)
    check_rehomed(None, Homing(np.array([0, 0]), 1), 5, "x")  # a first run stores, never refuses


def test_learning_cube_board_counts_from_the_zero_it_was_set_to(params):
    """The JSON protocol has no counter command: the host adds the zero it set to every position."""
    serial = {k: v for k, v in params["serial"].items() if k not in ("max_speed", "acceleration")}
    p = {**params, "serial": {**serial, "protocol": "learning-cube"}}  # its sketch's own speeds
    config = Params.of(p).board
    with VirtualBoard(2, protocol="learning-cube", time_scale=500.0, boot_delay=0.1) as vb:
        board = open_board(config, vb.path)
        try:
            board.move_to(np.array([120, 40]))
            board.set_zero()
            board.move_to(np.array([10, -5]))
            np.testing.assert_array_equal(board.wait_settled(), [10, -5])
            np.testing.assert_array_equal(vb.physical_positions(), [130, 35])
        finally:
            board.close()


def test_digital_twin_predicts_where_homing_lands(params, homed):
    """The twin's own homing on the nominal model lands as far from taut as the rig's did (within 3 steps)."""
    from pipeline.evaluate.model_based import twin_home
    from pipeline.rig.camera_setup import load_cameras

    nominal = load_finger(Params.of(params).rig, nominal=True)
    predicted = twin_home(nominal, load_cameras(Params.of(params).cameras), RecordConfig())
    error = homed[0].offsets - load_finger(Params.of(params).rig).ground_truth.taut_steps()
    assert np.all(np.abs(predicted) <= 5)
    assert np.all(np.abs(predicted - error) <= 3), (predicted, error)


def test_evaluate_drives_the_instance_homed_where_the_recording_was(params):
    """A table whose recording homed at taut + (2, -1) makes α = a act as the exact-homed a + (2, -1)."""
    from pipeline.evaluate.stage import homed_fingers
    from pipeline.table import make_table

    exact = load_finger(Params.of(params).rig)
    offsets = exact.ground_truth.taut_steps() + [2, -1]
    table = make_table(
        np.zeros((1, 2)),
        np.zeros((1, 18)),
        list(range(6)),
        source={"home": {"offsets": offsets.tolist()}},
    )
    finger, nominal = homed_fingers(Params.of(params), table)
    np.testing.assert_array_equal(finger.home, [2, -1])
    a = np.array([300.0, 100.0])
    np.testing.assert_allclose(
        finger.solve(a).marker(5).center, exact.solve(a + [2, -1]).marker(5).center, atol=1e-9
    )
    assert nominal.ground_truth.actual is nominal.spec and np.all(np.abs(nominal.home) <= 5)
    plain = make_table(np.zeros((1, 2)), np.zeros((1, 18)), list(range(6)))
    finger, nominal = homed_fingers(Params.of(params), plain)  # no homing recorded: both exact
    np.testing.assert_array_equal(finger.home, 0)
    np.testing.assert_array_equal(nominal.home, 0)
