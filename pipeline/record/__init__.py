"""The record stage: sweep a plan on the learning cube and write RGB-D frames and motor logs to MCAP.

:func:`record` runs the stage; :mod:`.layout` defines the file (topics, schemas, encodings);
:mod:`.plan` the samples and their order; :mod:`.segments` the crash-safe per-sample segments
and their merge; :mod:`.recording` reads a finished file's metadata.
"""

from pipeline.record.config import RecordConfig
from pipeline.record.layout import decode_image
from pipeline.record.plan import Plan, build_plan, schedule, serpentine
from pipeline.record.recorder import RecordResult, record
from pipeline.record.recording import message_counts, read_metadata
from pipeline.record.rig import Rig, open_rig

__all__ = [
    "Plan",
    "RecordConfig",
    "RecordResult",
    "Rig",
    "build_plan",
    "decode_image",
    "message_counts",
    "open_rig",
    "read_metadata",
    "record",
    "schedule",
    "serpentine",
]
