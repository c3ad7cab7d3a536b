"""The closed-loop report: a markdown table, a cumulative-distribution PNG and the numbers as JSON.

``closed_loop.md`` holds one row per method (mean, median, 95th percentile and maximum of the
shape and tip errors [mm]) and links ``closed_loop.png`` (the cumulative distribution of both
errors per method: the fraction of targets reached within a given error);
``closed_loop.json`` holds the same statistics, the per-target errors and the provenance that
decides whether the report is up to date. The three are written as one set owned by evaluate
(:func:`pipeline.outputs.write_set`); validate's ``report.md`` in the same folder links
``closed_loop.md``, and evaluate never writes into it. The PNG carries no timestamp or version metadata, so the
same evaluation gives the same bytes.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from pipeline._io import canonical_json
from pipeline.evaluate.closed_loop import ClosedLoop
from pipeline.outputs import write_set

__all__ = [
    "cdf_axes",
    "closed_loop_json",
    "closed_loop_markdown",
    "closed_loop_png",
    "report_paths",
    "write_report",
]

_STATS = ("mean", "median", "p95", "max")


def closed_loop_json(result: ClosedLoop, provenance: dict[str, Any]) -> dict[str, Any]:
    """The report's numbers: statistics, per-target errors and the provenance."""
    return {
        "schema": "softik.closed_loop",
        "schema_version": 1,
        "provenance": provenance,
        "marker_ids": list(result.marker_ids),
        "targets": {
            "count": len(result.targets),
            "redrawn": result.targets.redrawn,
            "alpha": result.targets.alpha.tolist(),
        },
        "methods": {m.name: m.summary() for m in result.methods},
        "per_target": {
            m.name: {
                "alpha": m.alpha.tolist(),
                "shape_mm": m.shape_mm.tolist(),
                "tip_mm": m.tip_mm.tolist(),
            }
            for m in result.methods
        },
    }


def _row(label: str, summary: dict[str, Any]) -> str:
    cells = [f"{summary['shape_mm'][k]:.3f}" for k in _STATS] + [
        f"{summary['tip_mm'][k]:.3f}" for k in _STATS
    ]
    failed = f" ({summary['failed']} failed)" if summary["failed"] else ""
    return f"| {label}{failed} | " + " | ".join(cells) + " |"


def closed_loop_markdown(data: dict[str, Any], describe: str) -> str:
    """The markdown report from :func:`closed_loop_json` output; ``describe`` says what was evaluated."""
    ids = data["marker_ids"]
    oracle = data["methods"]["oracle"]
    lines = [
        "# Closed-loop evaluation",
        "",
        describe,
        "",
        f"{data['targets']['count']} held-out targets: random whole-step motor commands on the perturbed "
        "virtual finger. Each method solves IK for the target's shape, the command is applied to the "
        "simulator, and the shape it reaches is compared with the target: **shape** error = mean "
        f"distance over markers {ids}, **tip** error = distance of marker {ids[-1]}, in mm.",
        "",
        "| method | shape mean | shape median | shape p95 | shape max | tip mean | tip median | tip p95 | tip max |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    lines += [_row(m["label"], m) for m in data["methods"].values()]
    count = max(1, data["targets"]["count"])
    sims = oracle["simulations"] / count
    lines += [
        "",
        f"The oracle searches the simulator itself ({sims:.1f} simulations per target), warm-started "
        "from the bundle's answer and from the nearest training sample: it is the accuracy limit of "
        "the robot at whole motor steps.",
    ]
    twin = data["methods"].get("model_based")
    if twin is not None:
        lines += [
            "",
            "The model-based row is a digital twin's controller: the same search on the *nominal* "
            "simulator (the design, without this instance's perturbation), started from a coarse "
            f"grid of it ({twin['simulations'] / count:.1f} nominal simulations per target, grid "
            "included), never from the bundle or the recording; its command is applied to the "
            "real instance like the others, so its error is the reality gap.",
        ]
    lines += [
        "",
        "![closed-loop error distributions](closed_loop.png)",
        "",
    ]
    return "\n".join(lines)


def cdf_axes(ax: Any, curves: dict[str, np.ndarray], xlabel: str) -> None:
    """Draw one empirical cumulative distribution per labelled array of errors [mm] on ``ax``.

    The x axis ends at the largest 99th percentile of the curves, so one method's outliers do
    not squash the others; NaNs (failed solves) count as never reached.
    """
    tops = [np.percentile(v[np.isfinite(v)], 99) for v in curves.values() if np.isfinite(v).any()]
    top = max(max(tops, default=1.0), 1e-3)
    for label, v in curves.items():
        x = np.sort(v[np.isfinite(v)])
        y = np.arange(1, x.size + 1) / max(1, v.size)
        ax.step(np.concatenate([[0.0], x]), np.concatenate([[0.0], y]), where="post",
                linewidth=1.6, label=label)  # fmt: skip
    ax.set_xlim(0.0, 1.05 * top)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction of targets within")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")


def closed_loop_png(data: dict[str, Any]) -> bytes:
    """Cumulative distributions of the shape and tip errors of every method, as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    per = data["per_target"]
    for ax, key, title in zip(
        axes, ("shape_mm", "tip_mm"), ("shape error (mean over markers)", "tip error"), strict=True
    ):
        curves = {data["methods"][m]["label"]: np.asarray(per[m][key], dtype=float) for m in per}
        cdf_axes(ax, curves, f"{title} [mm]")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def report_paths(out_dir: Path) -> list[Path]:
    """The files of the closed-loop report in ``out_dir``."""
    return [out_dir / "closed_loop.png", out_dir / "closed_loop.md", out_dir / "closed_loop.json"]


def write_report(out_dir: Path, data: dict[str, Any], describe: str) -> list[Path]:
    """Write ``closed_loop.{png,md,json}`` into ``out_dir`` as one set; returns the paths."""
    paths = report_paths(out_dir)
    files = {
        paths[0]: closed_loop_png(data),
        paths[1]: closed_loop_markdown(data, describe).encode("utf-8"),
        paths[2]: (canonical_json(data) + "\n").encode("utf-8"),
    }
    write_set("evaluate", out_dir, files, data["provenance"])
    return paths
