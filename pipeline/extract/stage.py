"""The extract stage: a recording in, a shape table out, with a summary of what happened.

1. Hash the parameters and the recording (on a thread, beside steps 3-4: hashlib releases the
   GIL); if the output already records both, do nothing.
2. Index the recording (:mod:`reader`); say how many samples were lost to damage.
3. Register every camera from the reference markers (:func:`tasks.register_task`).
4. Extract the samples in parallel, in batches of consecutive samples, one task per batch
   (:func:`tasks.markers_task`), through :func:`pipeline.compute.map_tasks`: on local worker
   processes or on a Dask cluster, whose workers open the recording themselves (a shared path
   or an fsspec URL). Results come back in sample order whatever ran them.
5. Write the shared shape table (:mod:`pipeline.table`) with calibration, per-marker spread,
   parameters and the recording's sha256 in its metadata.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.compute import map_tasks
from pipeline.config import params_hash
from pipeline.config.record import sweep_box
from pipeline.errors import ExtractError, TableError
from pipeline.extract.registration import CameraRegistration
from pipeline.extract.tasks import (
    SampleResult,
    Settings,
    centerline_task,
    markers_task,
    register_task,
)
from pipeline.outputs import claim
from pipeline.recording import source
from pipeline.recording.index import RecordingIndex, index_recording
from pipeline.table import make_table, read_metadata, read_table, write_table

__all__ = ["ExtractSummary", "run_extract"]

if TYPE_CHECKING:
    from pipeline.cluster import ClusterConfig

STAGE_VERSION = 1


@dataclass(frozen=True)
class ExtractSummary:
    """What one run of the stage did.

    Attributes:
        up_to_date: True when the output was already current and nothing was done.
        samples_in: Samples the recording was meant to hold (its plan, else the samples found).
        samples_written: Rows written to the table.
        lost: Samples lost to damage, with reasons.
        missing: Samples in which each marker was not seen, by id.
        registrations: Camera registrations.
        frames: Frames processed.
        seconds: Wall time [s].
        warnings: Warnings to show the user.
    """

    up_to_date: bool
    samples_in: int
    samples_written: int
    lost: tuple[tuple[int, str], ...] = ()
    missing: dict[int, int] = field(default_factory=dict)
    registrations: tuple[CameraRegistration, ...] = ()
    frames: int = 0
    seconds: float = 0.0
    warnings: tuple[str, ...] = ()


def _is_current(out: Path, sha: Future[str], phash: str) -> bool:
    """Whether ``out`` is a readable table of these params and this recording (whose hash is
    waited for only when the params match, so a fresh run hashes the recording while it
    extracts). The rows are read too: a table with a damaged data page is not current."""
    if not out.is_file():
        return False
    try:
        meta = read_metadata(out)
        src, prm = meta.get("source") or {}, meta.get("params") or {}
        if prm.get("hash") != phash or src.get("sha256") != sha.result():
            return False
        read_table(out)
    except TableError:
        return False
    return True


def _run_batch(task: tuple[Any, ...]) -> list[SampleResult]:
    """One batch: ``(task function, index, first, stop, settings, registrations)``."""
    fn, *args = task
    return fn(*args)


def _motor_limits(index: RecordingIndex, p: int) -> np.ndarray | None:
    """The motor box the recording swept [steps], shape (P, 2), if its metadata says.

    The motors' limits from the rig description, narrowed to the box the plan swept
    (:func:`pipeline.config.record.sweep_box`: ``sweep_min`` / ``sweep_max``, from home when the
    recording homed): a model is valid where the samples are.
    """
    for record in index.metadata.values():
        motors = (record.get("rig") or {}).get("motors") if isinstance(record, dict) else None
        if isinstance(motors, dict) and "min_steps" in motors and "max_steps" in motors:
            lim = np.stack(
                [np.asarray(motors["min_steps"], float), np.asarray(motors["max_steps"], float)],
                axis=1,
            )
            if lim.shape != (p, 2):
                continue
            plan = record.get("record") or {}
            lo, hi = sweep_box(
                lim[:, 0].astype(int), lim[:, 1].astype(int), plan.get("sweep_min") or (),
                plan.get("sweep_max") or (), bool(plan.get("home", False)),
            )  # fmt: skip
            if lo.shape == hi.shape == (p,):
                lim[:, 0], lim[:, 1] = np.maximum(lim[:, 0], lo), np.minimum(lim[:, 1], hi)
            return lim
    return None


def _homing(index: RecordingIndex) -> dict[str, Any] | None:
    """The recording's homing (taut points in the board's power-on steps), if it homed."""
    for record in index.metadata.values():
        home = record.get("home") if isinstance(record, dict) else None
        if isinstance(home, dict) and "offsets" in home:
            return {"offsets": [int(v) for v in home["offsets"]]}
    return None


def run_extract(
    recording: str | os.PathLike[str],
    out: str | os.PathLike[str],
    settings: Settings,
    recorded: dict[str, Any],
    *,
    mode: str = "markers",
    workers: int = 0,
    batch: int = 8,
    index: RecordingIndex | None = None,
    progress: Callable[[int, int], None] | None = None,
    cluster: ClusterConfig | None = None,
) -> ExtractSummary:
    """Extract shape vectors from ``recording`` into the shape table ``out``.

    Args:
        recording: The MCAP recording: a path, or an fsspec URL (``file://``, ``s3://``).
        out: The Parquet shape table to write.
        settings: Extraction settings, including the rig's marker sizes and reference markers.
        recorded: The parameters to record (and hash) in the table (the ``[extract]`` tables
            as given and the rig facts used: :meth:`pipeline.config.Params.extract_config`).
        mode: ``markers`` or ``centerline``.
        workers: Worker processes; 0 means one per core.
        batch: Samples per task.
        index: The recording's index, if already built.
        progress: Called with (samples done, samples total) as batches finish.
        cluster: Run the batches on this Dask cluster (``workers`` is then ignored); every
            worker must reach ``recording`` under the same name.

    Raises:
        RecordingError: The recording is missing, not MCAP, or misses a topic.
        ExtractError: No sample could be extracted, or a camera could not be registered.
        ClusterError: The cluster is unreachable (RecordingError naming the worker when a
            worker cannot read the recording).
    """
    with claim(out, "extract"):
        return _extract(
            recording, Path(out), settings, recorded, mode, workers, batch, index, progress, cluster
        )


def _extract(
    recording: str | os.PathLike[str],
    out: Path,
    settings: Settings,
    recorded: dict[str, Any],
    mode: str,
    workers: int,
    batch: int,
    index: RecordingIndex | None,
    progress: Callable[[int, int], None] | None,
    cluster: ClusterConfig | None,
) -> ExtractSummary:
    """:func:`run_extract` while holding ``out``."""
    t0 = time.perf_counter()
    recording = str(recording) if source.is_url(recording) else Path(recording)
    index = index if index is not None else index_recording(recording, settings.layout)
    # hashlib releases the GIL, so the recording is hashed on a thread beside the extraction
    hasher = ThreadPoolExecutor(1, thread_name_prefix="extract-sha256")
    sha_job = hasher.submit(source.sha256, recording)
    hasher.shutdown(wait=False)  # the thread ends when the hash is done
    phash = params_hash({"stage_version": STAGE_VERSION, "mode": mode, "params": recorded})
    if _is_current(out, sha_job, phash):
        os.utime(out)  # content is current; a newer mtime tells make so too
        return ExtractSummary(
            True, len(index.samples), len(index.samples), seconds=time.perf_counter() - t0
        )
    if not index.samples:
        damage = "; ".join(index.damage) or "no sample has both its start and end event"
        raise ExtractError(f"{recording}: nothing usable to extract ({damage}); re-record it")
    regs = register_task(index, settings)
    warnings = [w for r in regs.values() for w in r.warnings] + list(index.damage)
    n = len(index.samples)
    task_fn = centerline_task if mode == "centerline" else markers_task
    tasks = [(task_fn, index, a, min(a + batch, n), settings, regs) for a in range(0, n, batch)]
    chunks = map_tasks(
        _run_batch,
        tasks,
        workers,
        (lambda done: progress(min(done * batch, n), n)) if progress is not None else None,
        cluster=cluster,
    )
    results: list[SampleResult] = [r for chunk in chunks for r in chunk]
    good = [r for r in results if not r.lost]
    lost = tuple((r.sample, r.lost) for r in results if r.lost)
    planned = max(index.planned, n)
    never = planned - n
    if never > 0:
        warnings.append(
            f"{never} planned samples are not in the recording (it ends early or is damaged)"
        )
    if lost:
        warnings.append(
            f"{len(lost)} samples lost to damage: {sorted({why for _, why in lost})[:3]}"
        )
    if not good:
        raise ExtractError(
            f"{recording}: nothing usable to extract; all {n} samples are damaged ({lost[0][1]}); re-record it"
        )
    ids = settings.marker_ids if mode == "markers" else list(range(settings.centerline.stations))
    positions = np.stack([r.positions.reshape(-1) for r in good])  # (S, 3M)
    counts = np.stack([r.counts for r in good])  # (S, M)
    spread = np.stack([r.spread for r in good])
    sha = sha_job.result()
    table = make_table(
        alpha=np.stack([r.alpha for r in good]),
        shapes=positions,
        marker_ids=ids,
        counts=counts,
        split=np.array([r.split for r in good]),
        sample=np.array([r.sample for r in good], dtype=np.int64),
        frame="cube",
        motor_limits=_motor_limits(index, len(good[0].alpha)),
        calibration={"cameras": [regs[c].to_json() for c in sorted(regs)]},
        params={"hash": phash, "stage_version": STAGE_VERSION, "values": recorded},
        source={
            "path": source.name(recording),
            "sha256": sha,
            "samples_planned": planned,
            "samples_lost": [int(s) for s, _ in lost],
            "home": _homing(index),
            "spread_m": [
                [None if not np.isfinite(v) else round(float(v), 9) for v in row] for row in spread
            ],
        },
    )
    write_table(out, table)
    missing = {mid: int((counts[:, j] == 0).sum()) for j, mid in enumerate(ids)}
    return ExtractSummary(
        up_to_date=False,
        samples_in=planned,
        samples_written=len(good),
        lost=lost,
        missing=missing,
        registrations=tuple(regs[c] for c in sorted(regs)),
        frames=sum(r.frames for r in good),
        seconds=time.perf_counter() - t0,
        warnings=tuple(warnings),
    )
