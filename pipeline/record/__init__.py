"""The record stage: sweep a plan on the learning cube and write RGB-D frames and motor logs to MCAP.

:func:`record` runs the stage; :mod:`.plan` gives the samples and their order; :mod:`.segments`
the crash-safe per-sample segments and their merge. The file format (topics, schemas, encodings,
metadata, writer) is :mod:`pipeline.recording`, which ``extract`` reads through too.
"""

from pipeline.record.config import RecordConfig
from pipeline.record.plan import Plan, build_plan, schedule, serpentine
from pipeline.record.recorder import RecordResult, record
from pipeline.record.rig import Rig, open_rig

__all__ = [
    "Plan",
    "RecordConfig",
    "RecordResult",
    "Rig",
    "build_plan",
    "open_rig",
    "record",
    "schedule",
    "serpentine",
]
