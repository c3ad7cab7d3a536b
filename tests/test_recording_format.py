"""The recording format has one home, pipeline/recording/, that both ends use."""

from __future__ import annotations

import io
import re

import pytest

from pipeline.recording import layout
from pipeline.recording.messages import json_message
from pipeline.recording.writer import Message, write_mcap
from tests.conftest import REPO


def _format_literals() -> list[str]:
    """Every topic, schema name, metadata name and magic the layout defines, as spelt in code."""
    specs = layout.episode_channel_specs(2, "jpeg") + layout.channel_specs(1, "raw", "raw")
    names = {t for t, *_ in specs} | {s for _, _, s, _, _ in specs}
    names |= {layout.METADATA_NAME, layout.EPISODE_METADATA_NAME, "/{cam}/", "MCAP0"}
    return sorted(names)


def test_no_topic_schema_or_magic_is_spelt_outside_the_recording_package():
    """No module of pipeline/ outside pipeline/recording/ writes a topic, schema name or the magic."""
    literals = _format_literals()
    found = []
    for path in sorted((REPO / "pipeline").rglob("*.py")):
        if "recording" in path.relative_to(REPO / "pipeline").parts[:1]:
            continue
        text = path.read_text()
        found += [f"{path.relative_to(REPO)}: {s}" for s in literals if s in text]
    assert found == []


@pytest.mark.parametrize("cam", [0, 1, 3])
def test_the_reader_s_topic_templates_parse_the_writer_s_topics(cam):
    """Layout.camera_of gives back the camera and kind of each topic the writer names."""
    lay = layout.Layout()
    name = layout.camera_name(cam)
    assert lay.camera_of(layout.color_topic(cam)) == (name, "color")
    assert lay.camera_of(layout.depth_topic(cam)) == (name, "depth")
    assert lay.camera_of(layout.info_topic(cam)) == (name, "info")
    assert lay.camera_of(layout.SAMPLE_TOPIC) is None
    assert re.fullmatch(r"cam\d+_color_optical_frame", layout.frame_id(cam))


def test_a_written_recording_starts_and_ends_with_the_layout_s_magic():
    """The file the writer makes (mcap's own Writer) opens and closes with layout.MAGIC."""
    fh = io.BytesIO()
    channels = layout.channel_specs(1, "png", "png")
    write_mcap(fh, channels, [Message(0, 1, 0, json_message({"event": "start"}))])
    data = fh.getvalue()
    assert data[:8] == layout.MAGIC and data[-8:] == layout.MAGIC
