"""What ``softik extract`` does around the stage: params, progress bar and the printed summary."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path

from pipeline.config.params import Params
from pipeline.extract.stage import ExtractSummary, run_extract
from pipeline.recording.index import index_recording

__all__ = ["run_from_params", "print_summary"]


def run_from_params(
    recording: str | os.PathLike[str],
    out: str | os.PathLike[str],
    params: Params,
    *,
    mode: str | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> ExtractSummary:
    """Run the stage with settings from ``params`` (``mode``, ``workers`` and ``scheduler``
    override them; a scheduler, from here or ``[compute] scheduler``, runs it on that Dask
    cluster). ``progress`` (samples done, total): a caller's own bar, drawn instead of this
    stage's (``record`` extracting an adaptive plan's samples between rounds)."""
    if mode is not None:
        params = params.replace("extract", mode=mode)
    index = index_recording(recording)
    config = params.extract_config(index)
    compute = params.compute_config(scheduler)
    n_workers = compute.workers if workers is None else workers
    cluster = compute.cluster

    def go(progress: Callable[[int, int], None] | None = None) -> ExtractSummary:
        return run_extract(
            recording,
            out,
            config.settings,
            config.params,
            mode=config.mode,
            workers=n_workers,
            batch=config.batch,
            index=index,
            progress=progress,
            cluster=cluster,
        )

    if progress is not None:
        return go(progress)
    from pipeline._progress import progress_bar

    label = "extract" if cluster is None else f"extract on {cluster.address}"
    with progress_bar(quiet or not sys.stderr.isatty()) as bar:
        return go(bar.counter(label, total=len(index.samples)))


def print_summary(s: ExtractSummary, out: str | os.PathLike[str]) -> None:
    """Print the run's summary: samples, missing markers, calibration residuals, time."""
    out = Path(out)
    if s.up_to_date:
        print(f"{out} is up to date ({s.samples_written} samples)")
        return
    print(
        f"wrote {out}: {s.samples_written} of {s.samples_in} samples, {s.frames} frames in {s.seconds:.1f} s ({s.frames / max(s.seconds, 1e-9):.0f} frames/s)"
    )
    if s.missing:
        print(
            "  missing per marker: " + ", ".join(f"{k}: {v}" for k, v in sorted(s.missing.items()))
        )
    for r in s.registrations:
        pos = ", ".join(f"{v * 1e3:.1f}" for v in r.position)
        print(
            f"  {r.camera}: at ({pos}) mm, {len(r.marker_ids)} reference markers, reprojection {r.reprojection_rms_px:.3f} px, depth {r.depth_rms_m * 1e3:.3f} mm"
        )
    for w in s.warnings:
        print(f"warning: {w}", file=sys.stderr)
