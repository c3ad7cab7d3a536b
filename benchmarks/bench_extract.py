"""Extraction on the default virtual recording, side by side with simulator truth.

Figures (targets from the extract issue):
- marker-position error vs simulator truth: median <= 0.5 mm, 95th percentile <= 1.5 mm;
- estimated camera poses vs the configured (true) poses: <= 1 mm and <= 0.3 deg;
- end-to-end speed >= 100 frames/s on this 2-core machine, with peak memory.

Makes ``data/raw/default.mcap`` with ``softik record`` when it is absent. Simulator truth is
used here, to grade; it never enters ``pipeline.extract``. Writes an error histogram to
``reports/extract_errors.png``.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from pipeline.config import load_params  # noqa: E402
from pipeline.config.extract import recorded_params  # noqa: E402
from pipeline.config.params import Params  # noqa: E402
from pipeline.extract.cli_support import run_from_params  # noqa: E402
from pipeline.recording.index import index_recording  # noqa: E402
from pipeline.table import read_table  # noqa: E402

RECORDING = REPO / "data" / "raw" / "default.mcap"


def _peak_mb() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, kids) / 1024.0


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _angle_deg(r_est: np.ndarray, r_true: np.ndarray) -> float:
    c = (np.trace(r_est.T @ r_true) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def main(recording: Path = RECORDING) -> None:
    """Grade extraction of ``recording`` (default ``data/raw/default.mcap``)."""
    if recording == RECORDING and not RECORDING.is_file():
        print(f"{RECORDING} absent: recording it with softik record")
        subprocess.run(
            [sys.executable, "-m", "pipeline.cli", "record", "--out", str(RECORDING), "--quiet"],
            cwd=REPO,
            check=True,
        )
    params = load_params(REPO / "params.toml")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.parquet"
        t0, c0 = time.perf_counter(), _cpu_s()
        summary = run_from_params(recording, out, Params.of(params), quiet=True)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
        table = read_table(out)
    peak = _peak_mb()

    from pipeline.rig.camera_setup import load_cameras
    from pipeline.rig.finger import load_finger

    index = index_recording(recording)
    rp = recorded_params(index) or params
    seeds = next(
        (
            m["seed"]
            for m in index.metadata.values()
            if isinstance(m, dict) and isinstance(m.get("seed"), dict)
        ),
        {},
    )
    finger = load_finger(Params.of(rp).rig, seed=seeds.get("robot"))
    ids = list(table.marker_ids)
    truth = []
    for a in table.alpha:
        state = finger.solve(a)
        truth.append(np.stack([state.marker(i).center for i in ids]))
    truth = np.array(truth)  # (S, M, 3)
    est = table.shapes.reshape(len(table.alpha), len(ids), 3)
    err = np.linalg.norm(est - truth, axis=2) * 1e3  # (S, M) [mm]
    seen = np.isfinite(err)
    e = err[seen]
    med, p95, worst = float(np.median(e)), float(np.percentile(e, 95)), float(np.max(e))

    print(
        f"recording: {recording} ({recording.stat().st_size / 1e6:.0f} MB), {summary.samples_written} samples, {summary.frames} frames, {len(summary.registrations)} cameras"
    )
    print(
        f"marker error median      {med:7.3f} mm   (target <= 0.5 mm)   {'ok' if med <= 0.5 else 'MISSED'}"
    )
    print(
        f"marker error p95         {p95:7.3f} mm   (target <= 1.5 mm)   {'ok' if p95 <= 1.5 else 'MISSED'}"
    )
    print(f"marker error max         {worst:7.3f} mm")
    print(
        "per marker median [mm]:  "
        + ", ".join(f"{i}: {np.nanmedian(err[:, j]):.3f}" for j, i in enumerate(ids))
    )
    print(f"marker observations missing: {int((~seen).sum())} of {seen.size}")
    cams = load_cameras(Params.of(rp).cameras)
    for reg, cam in zip(summary.registrations, cams, strict=False):
        dp = float(np.linalg.norm(reg.position - cam.pose.position)) * 1e3
        da = _angle_deg(reg.rotation, cam.pose.rotation)
        ok = "ok" if dp <= 1.0 and da <= 0.3 else "MISSED"
        print(
            f"{reg.camera} pose error     {dp:7.3f} mm, {da:6.3f} deg   (target <= 1 mm, <= 0.3 deg)   {ok}   [reprojection {reg.reprojection_rms_px:.3f} px, depth {reg.depth_rms_m * 1e3:.3f} mm]"
        )
    fps = summary.frames / wall
    cores = os.cpu_count() or 1
    load = os.getloadavg()[0]
    print(
        f"cpu time                 {cpu / summary.frames * 1e3:7.1f} ms per frame, so {cores * summary.frames / cpu:.0f} frames/s on {cores} idle cores (load average during the run: {load:.1f})"
    )
    print(
        f"speed                    {fps:7.1f} frames/s (target >= 100), {wall:.1f} s end to end   {'ok' if fps >= 100 else 'MISSED'}"
    )
    print(f"peak memory              {peak:7.0f} MB (largest process)")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    top = max(worst * 1.2, 1e-3)
    for j, i in enumerate(ids):
        col = err[:, j][np.isfinite(err[:, j])]
        ax.hist(col, bins=40, range=(0, top), histtype="step", label=f"marker {i}")
    for target, style in ((0.5, "--"), (1.5, ":")):
        if target <= top:
            ax.axvline(target, color="k", ls=style, lw=0.8)
    ax.set_title(f"median {med:.3f} mm (target 0.5), p95 {p95:.3f} mm (target 1.5)", fontsize=9)
    ax.set_xlabel("marker position error vs simulator truth [mm]")
    ax.set_ylabel("samples")
    ax.legend(fontsize=7)
    fig.tight_layout()
    (REPO / "reports").mkdir(exist_ok=True)
    fig.savefig(REPO / "reports" / "extract_errors.png", dpi=120)
    print("plot: reports/extract_errors.png")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else RECORDING)
