"""The reality gap, swept: data-driven IK against a digital twin as the instance drifts from its design.

For each scale c of ``[evaluate.gap] scales``, every ``[rig.instance]`` half-range of the
manufacturing deviations (stiffness, tendon offsets, rest curvature, mount tilt and shift) is
multiplied by c, with the same seed, so c = 0 is the nominal design itself and c = 2 a robot
twice as far from its drawing as the default one. The tendons' initial slack is not a
deviation from the design but how the robot was switched on, and homing removes it; it keeps
its default at every scale (at zero slack the motors would power on at their taut points,
where homing's reference image is already the start of the motion). Each scale then runs the chain a lab would run on that robot:

1. ``record`` a coarser plan (``grid`` levels per motor plus ``random`` samples, homed from the
   images) into ``data/raw/gap/``;
2. ``extract`` it into ``data/shapes/gap/``;
3. ``fit`` one model of ``order``, ``partition`` and ``regions`` (sized to that plan), fitted
   to ``target`` (the samples, or by default a thin-plate spline through them, as validate
   selects for the default bundle), and ``export`` it into ``models/gap/``;
4. the closed loop (:func:`pipeline.evaluate.stage.evaluate`, ``targets`` held-out targets)
   into ``reports/.../gap/scale-c/``.

``reality_gap.json`` gathers, per scale, the tip and shape error statistics of the bundle, the
model-based IK (the digital twin: the nominal simulator) and the oracle; ``reality_gap.png``
draws their medians and 95th percentiles against the scale. The scales are independent
robots, so they run side by side on the ``[compute] workers`` processes. Every stage keeps its own
up-to-date check, so a second run only re-reads; recordings are named by the hash of what they
depend on, so a changed parameter records anew instead of overwriting.
"""

from __future__ import annotations

import io
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline._io import canonical_json
from pipeline._progress import progress_bar
from pipeline.compute import map_tasks, resolve_workers
from pipeline.config import params_hash
from pipeline.config.evaluate import INSTANCE_SPREADS, gap_instance, scaled_instance
from pipeline.config.keys import default
from pipeline.config.params import Params
from pipeline.config.record import PARAM_TABLES
from pipeline.errors import ConfigError
from pipeline.outputs import write_set

__all__ = [
    "GAP_METHODS",
    "INSTANCE_SPREADS",
    "GapConfig",
    "GapResult",
    "gap_markdown_rows",
    "gap_png",
    "reality_gap",
]

GAP_METHODS = ("bundle", "model_based", "oracle")


@dataclass(frozen=True)
class GapConfig:
    """The ``[evaluate.gap]`` table.

    Attributes:
        scales: Factors on every ``[rig.instance]`` half-range, each >= 0, increasing.
        grid: Levels per motor of each scale's recording plan (>= 2).
        random: Random samples after the grid.
        order: Polynomial order of the fitted local models.
        partition: ``"grid"``, ``"kmeans"`` or ``"tree"``.
        regions: Number of regions (the plan must support it: a first-order tree leaf needs
            P + 1 samples).
        target: What the regions are fitted to: ``"samples"``, or ``"spline"`` (a thin-plate
            spline's predictions on a dense grid, :mod:`pipeline.models.distil`), as validate
            may select for the default bundle.
        targets: Held-out closed-loop targets per scale.
    """

    scales: tuple[float, ...] = default("evaluate.gap", "scales")
    grid: int = default("evaluate.gap", "grid")
    random: int = default("evaluate.gap", "random")
    order: int = default("evaluate.gap", "order")
    partition: str = default("evaluate.gap", "partition")
    regions: int = default("evaluate.gap", "regions")
    target: str = default("evaluate.gap", "target")
    targets: int = default("evaluate.gap", "targets")

    def __post_init__(self) -> None:
        scales = tuple(float(v) for v in self.scales)
        if not scales or any(not (np.isfinite(v) and v >= 0) for v in scales):
            raise ConfigError(f"[evaluate.gap] scales must be finite and >= 0, got {list(scales)}")
        if any(b <= a for a, b in zip(scales, scales[1:], strict=False)):
            raise ConfigError(f"[evaluate.gap] scales must increase, got {list(scales)}")
        object.__setattr__(self, "scales", scales)
        if self.grid < 2 or self.random < 0 or self.targets < 1:
            raise ConfigError(
                "[evaluate.gap] needs grid >= 2, random >= 0 and targets >= 1; "
                f"got {self.grid}, {self.random}, {self.targets}"
            )
        if self.target not in ("samples", "spline"):
            raise ConfigError(
                f'[evaluate.gap] target must be "samples" or "spline", got {self.target!r}'
            )
        if self.order < 1 or self.regions < 1:
            raise ConfigError(
                f"[evaluate.gap] order and regions must be >= 1, got {self.order}, {self.regions}"
            )

    def to_json(self) -> dict[str, Any]:
        """JSON-ready values."""
        d = asdict(self)
        d["scales"] = list(self.scales)
        return d


@dataclass(frozen=True)
class GapResult:
    """What :func:`reality_gap` wrote.

    Attributes:
        json: ``reality_gap.json``.
        png: ``reality_gap.png``.
        rows: Per scale: ``scale`` and ``methods`` (bundle, model_based, oracle: tip_mm and
            shape_mm statistics), as in the JSON.
    """

    json: Path
    png: Path
    rows: list[dict[str, Any]]


def _stages() -> tuple[Any, ...]:
    """The stage functions of the chain (imported here: they import the simulator and OpenCV)."""
    from pipeline.evaluate.stage import evaluate
    from pipeline.export import export_bundle
    from pipeline.extract.cli_support import run_from_params
    from pipeline.models.artifact import fit_file
    from pipeline.record import record

    return evaluate, export_bundle, run_from_params, fit_file, record


def _scale_name(scale: float) -> str:
    return f"scale-{scale:g}"


def _chain(
    params: Params,
    scale: float,
    cfg: GapConfig,
    root: Path,
    out: Path,
    quiet: bool,
    workers: int | None = None,
) -> dict[str, Any]:
    """Record, extract, fit, export and evaluate one scale; its row.

    Args:
        workers: Extraction's worker processes (None: ``[compute] workers``); 1 when the
            scales themselves run in parallel.
    """
    evaluate, export_bundle, run_from_params, fit_file, record = _stages()

    p = scaled_instance(params, scale, cfg)
    name = _scale_name(scale)
    depends = params_hash(p.only(PARAM_TABLES).tables())  # what the recording depends on
    raw = root / "data" / "raw" / "gap" / f"{name}-{depends[:12]}.mcap"
    table = root / "data" / "shapes" / "gap" / f"{name}.parquet"
    model = root / "models" / "gap" / f"{name}.model.npz"
    bundle = root / "models" / "gap" / f"{name}.bundle.npz"
    for path in (raw, table, model):
        path.parent.mkdir(parents=True, exist_ok=True)
    record(p, raw, quiet=quiet)
    run_from_params(raw, table, p, workers=workers, quiet=True)
    choice = {
        "order": cfg.order,
        "partition": cfg.partition,
        "regions": cfg.regions,
        "target": cfg.target,
    }
    fit_file(table, model, p.fit_config(**choice), p.fit)
    export_bundle(model, bundle, p.export, p.fit)
    result = evaluate(bundle, out / "gap" / name, p, table_path=table, quiet=quiet)
    methods = {m: {k: result.methods[m][k] for k in ("tip_mm", "shape_mm")} for m in GAP_METHODS}
    for m in GAP_METHODS:
        methods[m]["label"] = result.methods[m]["label"]
    return {"scale": scale, "report": f"gap/{name}/closed_loop.md", "methods": methods}


def _scale_task(task: tuple[Any, ...]) -> dict[str, Any]:
    """:func:`_chain` of one ``(params, scale, cfg, root, out, quiet, workers)`` task (picklable)."""
    return _chain(*task)


def reality_gap(
    params: Params,
    out_dir: str | Path,
    *,
    root: str | Path = ".",
    quiet: bool = True,
) -> GapResult:
    """Run the chain at every scale and write ``reality_gap.{json,png}`` into ``out_dir``.

    Args:
        params: The parameters (``[evaluate.gap]`` sets the sweep; each scale's chain runs
            on :func:`pipeline.config.evaluate.scaled_instance` of them).
        out_dir: Report folder, e.g. ``reports/default``.
        root: The checkout whose ``data/`` and ``models/`` receive each scale's files.
        quiet: No progress bars (each scale's own bars only when the scales run one by one).

    The scales are independent robots, so they run on ``[compute] workers`` processes (one
    per core by default), each scale's stages in order in one process; the rows come back in
    scale order whatever the scheduling.

    Raises:
        ConfigError: Bad ``[evaluate.gap]`` or other params.
        SoftIKError: A stage of the chain failed (its own message says which and why).
    """
    cfg = params.gap
    out, root = Path(out_dir), Path(root)
    workers = min(resolve_workers(params.compute_config().workers), len(cfg.scales))
    inner = 1 if workers > 1 else None  # one process per scale: no pool inside a pool
    tasks = [(params, scale, cfg, root, out, quiet or workers > 1, inner) for scale in cfg.scales]
    _stages()  # imported once, before the workers fork
    with progress_bar(quiet) as bar:
        done = bar.counter("reality gap (scales)", total=len(tasks))
        rows = map_tasks(_scale_task, tasks, workers, lambda n: done(n, len(tasks)))
    data = {
        "schema": "softik.reality_gap",
        "schema_version": 1,
        "config": cfg.to_json(),
        "instance": gap_instance(params),
        "rows": rows,
    }
    out.mkdir(parents=True, exist_ok=True)
    png, js = out / "reality_gap.png", out / "reality_gap.json"
    files = {png: gap_png(data), js: (canonical_json(data) + "\n").encode("utf-8")}
    write_set("gap", out, files, {"config": data["config"], "instance": data["instance"]})
    return GapResult(js, png, rows)


def gap_png(data: dict[str, Any]) -> bytes:
    """Median (solid) and 95th-percentile (dashed) tip and shape errors against the scale, PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = data["rows"]
    scales = [r["scale"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for ax, key, title in zip(
        axes, ("tip_mm", "shape_mm"), ("tip error", "shape error"), strict=True
    ):
        for i, m in enumerate(GAP_METHODS):
            colour = f"C{i}"
            label = rows[0]["methods"][m]["label"]
            med = [r["methods"][m][key]["median"] for r in rows]
            p95 = [r["methods"][m][key]["p95"] for r in rows]
            ax.plot(scales, med, "o-", color=colour, label=f"{label}: median")
            ax.plot(scales, p95, "s--", color=colour, alpha=0.6, label="95th percentile")
        ax.set_xlabel("instance spread (x the [rig.instance] half-ranges)")
        ax.set_ylabel(f"{title} [mm]")
        ax.set_xticks(scales)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def gap_markdown_rows(rows: list[dict[str, Any]]) -> list[str]:
    """A markdown table of median / p95 tip error per method and scale."""
    lines = [
        "| scale | " + " | ".join(f"{m} tip median / p95 [mm]" for m in GAP_METHODS) + " |",
        "| ---: | " + " | ".join("---:" for _ in GAP_METHODS) + " |",
    ]
    for r in rows:
        cells = [
            f"{r['methods'][m]['tip_mm']['median']:.3f} / {r['methods'][m]['tip_mm']['p95']:.3f}"
            for m in GAP_METHODS
        ]
        lines.append(f"| {r['scale']:g} | " + " | ".join(cells) + " |")
    return lines
