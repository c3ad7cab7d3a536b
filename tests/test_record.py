"""The record stage on the virtual board with tiny cameras: layout, faults, crash safety, resume."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from recording_rig import record_and_kill, tiny_params, tiny_rig

from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.errors import BoardTimeoutError, MotorLimitError, RecordingError
from pipeline.record import record
from pipeline.record.plan import build_plan
from pipeline.recording import decode_image, message_counts, read_metadata
from pipeline.recording.layout import color_topic, depth_topic, info_topic
from pipeline.rig.board import Faults

TESTS = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def params(params_file):
    """Tiny plan: 3x3 grid plus 2 random samples, one 32x24 camera."""
    return tiny_params(load_params(params_file))


@pytest.fixture(scope="module")
def reference(params, tmp_path_factory):
    """An uninterrupted, fault-free recording of the tiny plan, and the frames it captured."""
    cams: list = []
    out = tmp_path_factory.mktemp("ref") / "ref.mcap"
    record(
        Params.of(params),
        out,
        rig_factory=lambda p, seed=None, faults=None: tiny_rig(p, seed, faults, cams),
    )
    return out, cams


def _messages(path: Path) -> list[tuple[str, str, int, bytes]]:
    with open(path, "rb") as fh:
        return [
            (ch.topic, s.name, m.log_time, m.data)
            for s, ch, m in make_reader(fh).iter_messages(log_time_order=False)
        ]


def _starts(path: Path) -> list[dict]:
    return [
        json.loads(d)
        for t, _, _, d in _messages(path)
        if t == "/softik/sample" and json.loads(d)["event"] == "start"
    ]


def test_tiny_recording_reads_back_with_the_mcap_reader(reference):
    """Topics, schema names, message counts and zstd chunks are as specified; depth decodes exactly."""
    out, cams = reference
    counts = message_counts(out)
    assert counts == {
        "/softik/sample": 22,
        "/softik/motors/command": 11,
        "/softik/motors/state": 11,
        color_topic(0): 11,
        depth_topic(0): 11,
        info_topic(0): 11,
    }
    msgs = _messages(out)
    schemas = {t: s for t, s, _, _ in msgs}
    assert schemas[color_topic(0)] == "foxglove.CompressedImage"
    assert schemas[depth_topic(0)] == "foxglove.CompressedImage"
    assert schemas[info_topic(0)] == "foxglove.CameraCalibration"
    assert schemas["/softik/sample"] == "softik.SampleEvent"
    depths = [d for t, _, _, d in msgs if t == depth_topic(0)]
    got = decode_image("foxglove.CompressedImage", depths[4])
    assert got.dtype == np.uint16 and np.array_equal(got, cams[0].captured[4].depth)
    colors = [d for t, _, _, d in msgs if t == color_topic(0)]
    assert np.array_equal(
        decode_image("foxglove.CompressedImage", colors[4]), cams[0].captured[4].color
    )
    with open(out, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    times = [t for _, _, t, _ in msgs]
    assert times == sorted(times)


def test_events_follow_the_serpentine_plan_and_mark_the_split(reference):
    """Start events list every sample once, in serpentine order, grid then random."""
    starts = _starts(reference[0])
    assert [s["sample"] for s in starts] == list(range(11))
    assert [s["alpha"] for s in starts[:9]] == [
        [-1000, -1000],
        [-1000, 0],
        [-1000, 1000],
        [0, 1000],
        [0, 0],
        [0, -1000],
        [1000, -1000],
        [1000, 0],
        [1000, 1000],
    ]
    assert [s["split"] for s in starts] == ["grid"] * 9 + ["random"] * 2


def test_metadata_names_the_rig_the_plan_and_the_versions(reference):
    """The softik.recording metadata holds rig, params, depth scales, serials and the software version."""
    meta = read_metadata(reference[0])
    assert meta["software_version"].startswith("softik ")
    assert meta["depth_scales"] == {"cam0": 1e-4} and meta["serials"] == {"cam0": "tiny-0"}
    assert (
        meta["rig"]["motors"]["min_steps"] == [-1000, -1000]
        and meta["rig"]["board"]["protocol"] == "softik"
    )
    assert meta["plan"]["samples"] == 11 and meta["params"]["record"]["grid"] == 3


def test_same_params_give_a_byte_identical_file_and_a_rerun_does_nothing(
    params, reference, tmp_path
):
    """Recording again gives the same bytes; re-running on a finished file reports it up to date."""
    out = tmp_path / "again.mcap"
    record(Params.of(params), out, rig_factory=tiny_rig)
    assert out.read_bytes() == reference[0].read_bytes()
    before = out.stat().st_mtime_ns
    r = record(
        Params.of(params),
        out,
        rig_factory=lambda *a, **k: pytest.fail("the rig must not be opened"),
    )
    assert r.up_to_date and out.stat().st_mtime_ns == before


def test_faults_on_the_line_still_give_the_complete_recording(params, reference, tmp_path):
    """Corrupted, dropped and late frames are retried: every sample exactly once, file equal to a clean run."""
    faults = Faults(
        drop_reply=0.1,
        drop_byte=0.05,
        corrupt_reply=0.1,
        corrupt_command=0.1,
        delay_reply=0.05,
        delay=0.05,
        seed=5,
    )
    out = tmp_path / "faulty.mcap"
    r = record(Params.of(params), out, faults=faults, rig_factory=tiny_rig)
    assert r.retried > 0
    assert [s["sample"] for s in _starts(out)] == list(range(11))
    assert out.read_bytes() == reference[0].read_bytes()


_KILL_SCRIPT = """
import sys, time
sys.path.insert(0, {tests!r})
from recording_rig import record_and_kill, tiny_params, tiny_rig
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.record import record
from pipeline.record.plan import build_plan
import pipeline.record.segments as seg
write = seg.Parts.write
def slow_write(self, *a, **k):
    write(self, *a, **k)
    time.sleep(0.15)  # widen the window so the kill lands mid-run
seg.Parts.write = slow_write
p = tiny_params(load_params({params!r}))
p["record"].update({plan!r})
record(Params.of(p), {out!r}, rig_factory=tiny_rig)
"""

SOBOL = {"plan": "sobol", "budget": 9, "random": 2}
"""A Sobol plan as long as the tiny grid plan (9 + 2 samples)."""


def _kill_and_resume(params_file: Path, out: Path, plan: dict) -> tuple:
    """Record in a subprocess, SIGKILL it after 4 finished samples, then record again in-process.

    Returns:
        (samples kept by the kill, the resumed run's RecordResult).
    """
    script = _KILL_SCRIPT.format(tests=str(TESTS), params=str(params_file), out=str(out), plan=plan)
    env = {**os.environ, "PYTHONPATH": str(TESTS.parent)}
    kept = record_and_kill(script, out, 4, env)
    assert 4 <= kept < 11 and not out.exists()
    p = tiny_params(load_params(params_file))
    p["record"].update(plan)
    return kept, record(Params.of(p), out, rig_factory=tiny_rig)


def test_sigkill_mid_run_then_resume_equals_an_uninterrupted_recording(
    params_file, reference, tmp_path
):
    """A recorder killed with SIGKILL keeps its finished samples; re-running resumes and ends identical."""
    out = tmp_path / "killed.mcap"
    torn_merge = tmp_path / ".killed.mcap.x1y2.tmp"  # what a kill during the merge leaves behind
    torn_merge.write_bytes(b"MCAP half")
    kept, r = _kill_and_resume(params_file, out, {})
    assert r.resumed == kept and r.recorded == 11 - kept
    assert out.read_bytes() == reference[0].read_bytes()
    assert not out.with_name(out.name + ".parts").exists() and not torn_merge.exists()


def test_sobol_recording_killed_mid_run_resumes_to_the_uninterrupted_file(
    params, params_file, tmp_path
):
    """A Sobol plan's recorder killed with SIGKILL resumes and ends byte-identical to an unkilled run."""
    p = {**params, "record": {**params["record"], **SOBOL}}
    whole = record(Params.of(p), tmp_path / "whole.mcap", rig_factory=tiny_rig)
    starts = _starts(whole.out)
    want = build_plan(np.array([-1000] * 2), np.array([1000] * 2), 3, 2, 0, "sobol", 9)
    assert [s["alpha"] for s in starts] == want.alpha.tolist()
    assert read_metadata(whole.out)["plan"]["kind"] == "sobol"
    out = tmp_path / "killed.mcap"
    kept, r = _kill_and_resume(params_file, out, SOBOL)
    assert r.resumed == kept and r.recorded == 11 - kept
    assert out.read_bytes() == whole.out.read_bytes()


def test_out_of_limit_plan_is_refused_before_any_motion(params, tmp_path):
    """A sweep range beyond the motor limits raises MotorLimitError without opening the rig."""
    p = {**params, "record": {**params["record"], "sweep_max": [1000, 1200]}}
    with pytest.raises(MotorLimitError, match="motor 1 at 1200 steps, outside its limits"):
        record(
            Params.of(p),
            tmp_path / "x.mcap",
            rig_factory=lambda *a, **k: pytest.fail("nothing may move"),
        )
    assert not list(tmp_path.iterdir())


def test_dead_board_times_out_and_keeps_the_partial_recording(params, reference, tmp_path):
    """A board that dies mid-run raises BoardTimeoutError naming the kept samples; a re-run completes the file."""
    out = tmp_path / "dead.mcap"
    with pytest.raises(
        BoardTimeoutError,
        match=r"did not answer .* samples are kept in .*dead\.mcap\.parts; run the same command again",
    ):
        record(Params.of(params), out, faults=Faults(die_at=20), rig_factory=tiny_rig)
    kept = len(list(out.with_name("dead.mcap.parts").glob("sample-*.mcap")))
    assert 0 < kept < 11 and not out.exists()
    record(Params.of(params), out, rig_factory=tiny_rig)
    assert out.read_bytes() == reference[0].read_bytes()


def test_learning_cube_protocol_records_the_same_samples(params, reference, tmp_path):
    """The learning-cube firmware records the same samples, at its own 300 steps/s and 150 steps/s²."""
    serial = {k: v for k, v in params["serial"].items() if k not in ("max_speed", "acceleration")}
    p = {**params, "serial": {**serial, "protocol": "learning-cube", "boot_wait": 0.02}}
    out = tmp_path / "cube.mcap"
    record(Params.of(p), out, rig_factory=tiny_rig)
    board = read_metadata(out)["rig"]["board"]
    assert board["protocol"] == "learning-cube" and board["cube_firmware"] == "2M"
    assert read_metadata(out)["rig"]["motors"]["max_speed"] == [300, 300]
    assert _starts(out) == _starts(reference[0])  # same samples, positions and frames
    last = [max(m[2] for m in _messages(f)) for f in (out, reference[0])]  # log times [ns]
    assert last[0] > last[1]  # the moves take longer at the firmware's speed


def test_leaving_the_baud_out_is_the_protocols_baud(params, reference, tmp_path):
    """A [serial] table without baud records the same spec as one giving the protocol's baud."""
    out = tmp_path / "same.mcap"
    out.write_bytes(reference[0].read_bytes())
    serial = {k: v for k, v in params["serial"].items() if k != "baud"}
    res = record(Params.of({**params, "serial": serial}), out, rig_factory=tiny_rig)
    assert res.up_to_date  # the finished file is the same recording
    other = {**params, "serial": {**serial, "baud": 57600}}
    with pytest.raises(RecordingError, match="is not a finished recording of these parameters"):
        record(Params.of(other), out, rig_factory=tiny_rig)


def test_finished_recording_of_other_params_is_never_overwritten_without_force(
    params, reference, tmp_path
):
    """Other parameters on a finished file are refused; --force replaces it."""
    out = tmp_path / "kept.mcap"
    out.write_bytes(reference[0].read_bytes())
    p = {**params, "record": {**params["record"], "grid": 2}}
    with pytest.raises(RecordingError, match="is not a finished recording of these parameters"):
        record(Params.of(p), out, rig_factory=tiny_rig)
    assert out.read_bytes() == reference[0].read_bytes()
    r = record(Params.of(p), out, force=True, rig_factory=tiny_rig)
    assert r.samples == 6 and message_counts(out)["/softik/motors/command"] == 6


def test_unfinished_segments_of_other_params_are_refused(params, tmp_path):
    """A parts folder from another plan is not mixed into this one."""
    out = tmp_path / "mixed.mcap"
    with pytest.raises(BoardTimeoutError):
        record(Params.of(params), out, faults=Faults(die_at=20), rig_factory=tiny_rig)
    p = {**params, "record": {**params["record"], "random": 3}}
    with pytest.raises(RecordingError, match="unfinished recording of other parameters"):
        record(Params.of(p), out, rig_factory=tiny_rig)


def test_damaged_segment_is_dropped_and_recorded_again(params, reference, tmp_path):
    """A segment whose bytes were damaged fails its CRC at the merge, is removed, and the next run re-records it."""
    out = tmp_path / "damaged.mcap"
    with pytest.raises(BoardTimeoutError):
        record(Params.of(params), out, faults=Faults(die_at=20), rig_factory=tiny_rig)
    part = out.with_name("damaged.mcap.parts") / "sample-000000.mcap"
    data = bytearray(part.read_bytes())
    data[len(data) // 2] ^= 0xFF  # inside the chunk holding the images
    part.write_bytes(bytes(data))
    with pytest.raises(
        RecordingError,
        match="sample-000000.mcap is damaged .* it was removed: run the same command again",
    ):
        record(Params.of(params), out, rig_factory=tiny_rig)
    assert not part.exists() and not out.exists()
    r = record(Params.of(params), out, rig_factory=tiny_rig)
    assert r.recorded >= 1 and out.read_bytes() == reference[0].read_bytes()


def test_raw_image_messages_round_trip_with_their_row_step():
    """color_format / depth_format "raw": RawImage bytes decode to the same arrays, step = row bytes."""
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

    from pipeline.recording.images import encode_color, encode_depth

    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    depth = rng.integers(0, 65536, (24, 32), dtype=np.uint16)
    color_msg = encode_color(rgb[:, ::-1], 0, 7, "raw")  # a non-contiguous view
    depth_msg = encode_depth(depth, 1, 7, "raw")
    np.testing.assert_array_equal(decode_image("foxglove.RawImage", color_msg), rgb[:, ::-1])
    np.testing.assert_array_equal(decode_image("foxglove.RawImage", depth_msg), depth)
    assert RawImage.FromString(color_msg).step == 3 * 32
    assert RawImage.FromString(depth_msg).step == 2 * 32
