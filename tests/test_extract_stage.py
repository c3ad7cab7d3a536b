"""The extract stage on small synthetic recordings: accuracy, determinism, idempotence, damage."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from extract_recording import write_recording
from extract_scenes import default_lens, finger_markers, render, to_camera, wall_scene

from pipeline.errors import ExtractError, RecordingError
from pipeline.extract.stage import run_extract
from pipeline.extract.tasks import Settings
from pipeline.recording.index import index_recording
from pipeline.table import read_table

ALPHAS = [0.0, 100.0, 200.0, 300.0, 150.0, 50.0]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """Six samples of two frames from one camera, with the truth of every marker."""
    lens = default_lens()
    refs, rcc, pos = wall_scene()
    frames, truth = [], []
    for i, a in enumerate(ALPHAS):
        fm = finger_markers(a)
        truth.append(np.stack([m.center for m in fm]))
        planes = to_camera(refs + fm, rcc, pos)
        frames.append(
            [
                render(lens, planes, background_z=0.6, noise_m=0.0005, seed=10 * i + k)
                for k in range(2)
            ]
        )
    path = tmp_path_factory.mktemp("rec") / "small.mcap"
    write_recording(path, frames, lens, [[a, 0.0] for a in ALPHAS], chunk_size=200_000)
    settings = Settings(finger_sizes={0: 0.008, 1: 0.008, 2: 0.008}, references=tuple(refs))
    return path, np.array(truth), settings, (rcc, pos), frames, lens


def test_markers_are_within_half_a_millimetre_and_the_camera_within_one(recording, tmp_path):
    """Every marker of every sample is found within 0.5 mm; the camera pose within 1 mm, 0.3 deg."""
    path, truth, settings, (rcc, pos), _, _ = recording
    s = run_extract(path, tmp_path / "t.parquet", settings, {"k": 1}, workers=1)
    table = read_table(tmp_path / "t.parquet")
    err = np.linalg.norm(table.shapes.reshape(-1, 3, 3) - truth, axis=2)
    assert err.max() < 5e-4
    assert (table.counts == 2).all() and s.missing == {0: 0, 1: 0, 2: 0}
    reg = s.registrations[0]
    assert np.linalg.norm(reg.position - pos) < 1e-3
    assert np.degrees(np.arccos(np.clip((np.trace(reg.rotation.T @ rcc) - 1) / 2, -1, 1))) < 0.3
    meta = table.metadata
    assert meta["frame"] == "cube" and meta["calibration"]["cameras"][0]["camera"] == "cam0"
    assert len(meta["source"]["sha256"]) == 64 and meta["s0"][0] is not None


def test_output_is_byte_identical_for_any_worker_count(recording, tmp_path):
    """One worker and two workers with different batches write the same bytes."""
    path, _, settings, _, _, _ = recording
    run_extract(path, tmp_path / "a.parquet", settings, {"k": 1}, workers=1, batch=6)
    run_extract(path, tmp_path / "b.parquet", settings, {"k": 1}, workers=2, batch=2)
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()


def test_a_second_run_with_the_same_inputs_does_nothing(recording, tmp_path):
    """Unchanged recording and params: up to date, content untouched; changed params: rewritten."""
    path, _, settings, _, _, _ = recording
    out = tmp_path / "t.parquet"
    run_extract(path, out, settings, {"k": 1}, workers=1)
    before = out.read_bytes()
    assert run_extract(path, out, settings, {"k": 1}, workers=1).up_to_date
    assert out.read_bytes() == before
    assert not run_extract(path, out, settings, {"k": 2}, workers=1).up_to_date


def _chunk_offsets(path: Path) -> list[int]:
    return [c.offset for c in index_recording(path).chunks]


def test_a_truncated_recording_keeps_every_complete_sample(recording, tmp_path):
    """Cut mid-chunk: the complete samples are extracted and the lost ones reported."""
    path, truth, settings, _, _, _ = recording
    data = path.read_bytes()
    offsets = _chunk_offsets(path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: offsets[len(offsets) // 2] + 100])
    s = run_extract(cut, tmp_path / "t.parquet", settings, {}, workers=1)
    assert 0 < s.samples_written < len(ALPHAS) and s.samples_in == len(ALPHAS)
    assert any("planned samples are not in the recording" in w for w in s.warnings)
    assert any("cut short" in w for w in s.warnings)
    table = read_table(tmp_path / "t.parquet")
    assert table.sample.tolist() == list(range(s.samples_written))
    assert (
        np.linalg.norm(table.shapes.reshape(-1, 3, 3) - truth[: s.samples_written], axis=2).max()
        < 5e-4
    )


def test_a_chunk_with_a_bad_crc_loses_only_its_samples(recording, tmp_path):
    """A corrupted chunk's samples are reported lost; every other sample is extracted."""
    path, _, settings, _, _, _ = recording
    data = bytearray(path.read_bytes())
    offsets = _chunk_offsets(path)
    victim = offsets[len(offsets) // 2]
    # flip bytes inside the compressed payload (after the 9-byte record header and chunk fields)
    (n_comp,) = struct.unpack_from("<I", data, victim + 9 + 28)
    payload = victim + 9 + 32 + n_comp + 8
    for k in range(64):
        data[payload + 1000 + k] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    s = run_extract(bad, tmp_path / "t.parquet", settings, {}, workers=1)
    assert 0 < s.samples_written < len(ALPHAS) and s.samples_in == len(ALPHAS)
    assert any("damaged" in w for w in s.warnings)
    assert len(read_table(tmp_path / "t.parquet").sample) == s.samples_written


def test_nothing_usable_is_an_error(recording, tmp_path):
    """A recording cut before its first sample ends gives an ExtractError."""
    path, _, settings, _, _, _ = recording
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: _chunk_offsets(path)[1]])
    with pytest.raises(ExtractError, match="nothing usable"):
        run_extract(cut, tmp_path / "t.parquet", settings, {}, workers=1)


def test_a_file_that_is_not_mcap_is_refused(tmp_path):
    """A non-MCAP file gives a RecordingError naming the problem."""
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"PK\x03\x04 this is a zip file" * 10)
    with pytest.raises(RecordingError, match="not an MCAP file"):
        index_recording(bad)


def test_a_missing_topic_lists_the_available_ones(recording, tmp_path):
    """Without the sample-event topic the error lists what the recording has."""
    from pipeline.recording.layout import Layout

    path = recording[0]
    with pytest.raises(RecordingError, match=r"available: \[.*/cam0/color/image_raw"):
        index_recording(path, Layout(events="/nope"))


def test_an_unexpected_image_encoding_is_refused(recording, tmp_path):
    """Colour frames in an encoding extraction cannot read give a clear ExtractError."""
    _, _, settings, _, frames, lens = recording
    odd = tmp_path / "odd.mcap"
    write_recording(odd, frames[:1], lens, [[0.0, 0.0]], color_encoding="yuv422")
    with pytest.raises(RecordingError, match="/cam0/color/image_raw.*'yuv422' not supported"):
        run_extract(odd, tmp_path / "t.parquet", settings, {}, workers=1)


def test_a_worker_reads_only_the_chunks_of_its_samples(recording, monkeypatch):
    """iter_samples over one sample seeks to the chunks overlapping it, not through the file."""
    from pipeline.recording import reader

    path = recording[0]
    index = index_recording(path)
    seen: list[int] = []
    original = reader.read_chunk

    def counting(fh, offset):
        seen.append(offset)
        return original(fh, offset)

    monkeypatch.setattr(reader, "read_chunk", counting)
    s = index.samples[3]
    (sf,) = list(reader.iter_samples(index, 3, 4))
    assert not sf.lost and len(sf.frames["cam0"]) == 2
    overlapping = {c.offset for c in index.chunks if c.end >= s.start and c.start <= s.end}
    assert set(seen) == overlapping and len(seen) < len(index.chunks) / 2
