"""Writing a study's outputs: ``cv.csv``, ``report.md``, ``fig5.png`` and ``selected.json``.

``cv.csv`` is tidy: one row per (partition, order, regions, target, fold) with exactly the
columns of :data:`pipeline.validate.study.CV_COLUMNS`, then one per (peer, fold) with the
peer's name as ``partition``, ``order``, ``target`` and the IK columns empty and ``regions`` 1. ``selected.json`` names the configuration chosen
by cross-validation for ``softik export``: partition, order, regions (and grid shape), the full
fit configuration, the input table's path and sha256, the metric and the orders the selection
was allowed, and the best configuration over every order. It holds no wall-clock timings, so
the same study writes the same bytes; ``report.md`` links evaluate's ``closed_loop.md`` and sets the selection's IK query time beside
the best-over-every-order configuration's. The run writes the four as one set (:func:`pipeline.outputs.write_set`).
"""

from __future__ import annotations

import csv
import io
import json
from typing import Any

import numpy as np

from pipeline.export import SELECTION_SCHEMA, SELECTION_SCHEMA_VERSION
from pipeline.validate.study import CV_COLUMNS, StudyResult
from pipeline.validate.summary import TIMING_METRICS, Summary

__all__ = ["cv_csv_text", "report_text", "selected_text"]


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def cv_csv_text(result: StudyResult) -> str:
    """``cv.csv``: the tidy per-fold table."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CV_COLUMNS)
    for row in result.rows + result.peers:
        writer.writerow([_fmt(row[c]) for c in CV_COLUMNS])
    return buf.getvalue()


def selected_config(summary: Summary, fit: dict[str, Any]) -> dict[str, Any]:
    """The fit configuration of the selected model (``fit``: the base FitConfig as JSON)."""
    best = summary.best
    shape = [int(v) for v in best["grid_shape"].split("x")] if best["grid_shape"] else None
    return {
        **fit,
        "partition": best["partition"],
        "order": best["order"],
        "regions": best["regions"],
        "grid_shape": shape,
        "target": best["target"],
    }


def selected_text(
    summary: Summary,
    fit: dict[str, Any],
    table: str,
    table_sha256: str,
    provenance: dict[str, Any],
) -> str:
    """``selected.json``: what export should fit on the whole table."""
    best = summary.best
    doc = {
        "schema": SELECTION_SCHEMA,
        "schema_version": SELECTION_SCHEMA_VERSION,
        "partition": best["partition"],
        "order": best["order"],
        "regions": best["regions"],
        "grid_shape": best["grid_shape"] or None,
        "target": best["target"],
        "fit": selected_config(summary, fit),
        "table": table,
        "table_sha256": table_sha256,
        "select_by": summary.select_by,
        "select_orders": list(summary.select_orders),
        "cv": {
            "mean": _accuracy(best["mean"]),
            "std": _accuracy(best["std"]),
            "folds": best["folds"],
        },
        "best_any_order": {
            "partition": summary.best_any_order["partition"],
            "order": summary.best_any_order["order"],
            "regions": summary.best_any_order["regions"],
            "grid_shape": summary.best_any_order["grid_shape"] or None,
            "target": summary.best_any_order["target"],
            "cv_mean": _accuracy(summary.best_any_order["mean"]),
        },
        "provenance": provenance,
    }
    return json.dumps(doc, indent=2, sort_keys=True) + "\n"


def _accuracy(metrics: dict[str, float]) -> dict[str, float]:
    """The metrics without the wall-clock timings, which differ from run to run."""
    return {k: v for k, v in metrics.items() if k not in TIMING_METRICS}


def _name(c: dict[str, Any] | None) -> str:
    if c is None:
        return "none"
    grid = f" ({c['grid_shape']})" if c["grid_shape"] else ""
    regions = f"{c['regions']} region" + ("" if c["regions"] == 1 else "s")
    spline = ", fitted to the spline" if c.get("target") == "spline" else ""
    return f"{c['partition']}, order {c['order']}, {regions}{grid}{spline}"


def _orders(orders: tuple[int, ...]) -> str:
    return f"order {orders[0]}" if len(orders) == 1 else "orders " + ", ".join(map(str, orders))


def _selected_section(summary: Summary, selected_path: str) -> list[str]:
    """The selection, the orders it was allowed, and the best configuration over every order."""
    best, top = summary.best, summary.best_any_order
    m = best["mean"]
    lines = [
        f"By mean `{summary.select_by}` over the folds, among configurations of "
        f"{_orders(summary.select_orders)} (`[validate] select_orders`): **{_name(best)}** — "
        f"forward error {m['forward_mean_mm']:.3f} mm mean, {m['forward_p95_mm']:.3f} mm p95; "
        f"IK control error {m['ik_alpha_error']:.2f} steps, shape residual "
        f"{m['ik_residual_mm']:.3f} mm. Written to `{selected_path}`.",
        "",
    ]
    if top is best:
        return lines + ["It is also the best configuration over every order the study compared."]
    lines += [
        "Beside it, the best configuration over every order the study compared (accuracy "
        "against IK speed):",
        "",
        "| configuration | forward mean [mm] | forward p95 [mm] | IK residual [mm] | IK query [µs] |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for label, c in (("selected", best), ("best over every order", top)):
        cm = c["mean"]
        lines.append(
            f"| {label}: {_name(c)} | {cm['forward_mean_mm']:.3f} | {cm['forward_p95_mm']:.3f} "
            f"| {cm['ik_residual_mm']:.3f} | {cm['ik_query_s'] * 1e6:.1f} |"
        )
    return lines + [
        "",
        "IK query: mean time per held-out goal in a batch. First-order IK on grid and tree "
        "regions is an exact box-constrained QP per region; k-means cells (polytopes) and higher "
        "orders (projected Levenberg–Marquardt) are solved iteratively. To "
        f"export the most accurate configuration instead, set `select_orders = []` (any order) "
        f"or `select_orders = [{top['order']}]` under `[validate]` in params.toml.",
    ]


def _peers_section(summary: Summary) -> list[str]:
    """The peers beside the best first-order configuration of each target and the selection."""
    top = summary.best_peer
    if top is None:
        return []
    lines = [
        "## Peers",
        "",
        "Generic regressors fitted on the same training folds and scored on the same held-out "
        "samples (`[validate] peers`). They have no exact IK, so they are never selected or "
        "exported: rbf is a thin-plate spline (smoothing by inner 3-fold cross-validation in "
        "each training fold), gp a Gaussian process (anisotropic RBF + white-noise kernel on "
        "z-scored α).",
        "",
        "| model | forward mean [mm] | forward p95 [mm] | against the best peer | fit [ms] |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    ref = top["mean"]["forward_mean_mm"]

    def row(label: str, c: dict[str, Any]) -> str:
        m = c["mean"]
        gap = 100.0 * (m["forward_mean_mm"] / ref - 1.0)
        return (
            f"| {label} | {m['forward_mean_mm']:.3f} ± {c['std']['forward_mean_mm']:.3f} "
            f"| {m['forward_p95_mm']:.3f} | {gap:+.1f} % | {m['fit_s'] * 1e3:.0f} |"
        )

    lines += [row(f"peer {p['partition']}", p) for p in summary.peers]
    complete = [c for c in summary.configs if c["folds"] == top["folds"] and c["order"] == 1]
    for target, label in (("samples", "fitted to the samples"), ("spline", "fitted to the spline")):
        mine = [c for c in complete if c["target"] == target]
        if mine:
            c = min(mine, key=lambda c: c["mean"]["forward_mean_mm"])
            lines.append(row(f"best first order {label}: {_name(c)}", c))
    lines.append(row(f"selected: {_name(summary.best)}", summary.best))
    gap = summary.best["mean"]["forward_mean_mm"] - ref
    verdict = (
        f"at least as accurate as the best peer ({top['partition']}, {ref:.3f} mm), by "
        f"{-gap:.3f} mm"
        if gap <= 0
        else f"behind the best peer ({top['partition']}, {ref:.3f} mm) by {gap:.3f} mm "
        f"({100 * gap / ref:.1f} %)"
    )
    return lines + ["", f"The selection is {verdict}.", ""]


def _overtaking_section(summary: Summary) -> list[str]:
    """Each global model against the fewest first-order regions that beat it at IK, and how
    fast the global forward error falls with the order (fast: a smooth map one polynomial
    fits; slow: features local models resolve better)."""
    rows = summary.overtaking
    if not rows:
        return []
    lines = [
        "",
        "### Local first-order models against each global model, in IK",
        "",
        "| global model | forward mean [mm] | IK control error [steps] | fewest first-order regions below it in IK | their IK error [steps] |",
        "| --- | ---: | ---: | --- | ---: |",
    ]
    for row in rows:
        g, loc = row["global"]["mean"], row["local"]
        beat = (
            f"{_name(loc)} | {loc['mean']['ik_alpha_error']:.2f}"
            if loc
            else "none of the study's | –"
        )
        lines.append(
            f"| order {row['order']} | {g['forward_mean_mm']:.3f} | {g['ik_alpha_error']:.2f} | {beat} |"
        )
    errors = [r["global"]["mean"]["forward_mean_mm"] for r in rows]
    orders = [r["order"] for r in rows]
    if len(rows) > 1 and min(errors) > 0:
        rate = (errors[0] / errors[-1]) ** (1.0 / (orders[-1] - orders[0]))
        lines += [
            "",
            f"From order {orders[0]} to {orders[-1]} each order divides the global forward error by "
            f"{rate:.2f} on average (geometric mean). A large factor means a smooth map that one "
            "polynomial fits, and local first-order models then overtake only the lower orders; "
            "a factor near 1 means features smaller than the box (a kink, a tendon going slack, "
            "contact) that local models resolve better "
            "(docs/models.md, *Local against global*).",
        ]
    return lines


def _line(c: dict[str, Any]) -> str:
    m, s = c["mean"], c["std"]
    return (
        f"| {c['partition']} | {c['order']} | {c['regions']}"
        f"{' (' + c['grid_shape'] + ')' if c['grid_shape'] else ''} | {c['target']} | {c['folds']} "
        f"| {m['forward_mean_mm']:.3f} ± {s['forward_mean_mm']:.3f} | {m['forward_p95_mm']:.3f} "
        f"| {m['ik_alpha_error']:.2f} ± {s['ik_alpha_error']:.2f} | {m['ik_residual_mm']:.3f} "
        f"| {m['fit_s'] * 1e3:.1f} | {m['ik_query_s'] * 1e6:.1f} |"
    )


def report_text(
    summary: Summary,
    result: StudyResult,
    *,
    table: str,
    table_sha256: str,
    folds: int,
    selected_path: str,
) -> str:
    """``report.md``: the selection, the crossover, k-means versus the selection, the table."""
    best, glob = summary.best, summary.best_global
    lines = [
        f"# Cross-validation of `{table}`",
        "",
        f"{folds}-fold cross-validation; table sha256 `{table_sha256[:16]}…`; "
        f"{len(result.rows)} scored (configuration, fold) pairs in {result.seconds:.1f} s "
        f"{f'on {result.workers} worker(s)' if result.workers else 'on a Dask cluster'}.",
        "",
        "![validation error against number of models](fig5.png)",
        "",
        "## Selected",
        "",
        *_selected_section(summary, selected_path),
        "",
        *_peers_section(summary),
        "## Local first-order models fitted to the samples against the best global model",
        "",
    ]
    if glob is not None:
        lines.append(
            f"Best global model: order {glob['order']}, forward error {glob['mean']['forward_mean_mm']:.3f} mm, "
            f"IK control error {glob['mean']['ik_alpha_error']:.2f} steps."
        )
        lines.append("")
        lines += [
            "| partition | first-order regions reaching it | its forward error [mm] | best first-order | its forward error [mm] | its IK error [steps] |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for partition, cross in summary.crossover.items():
            bf = summary.best_first_order.get(partition)
            reach = (
                f"{cross['regions']} | {cross['mean']['forward_mean_mm']:.3f}"
                if cross
                else "not reached | –"
            )
            best_txt = (
                f"{bf['regions']} regions | {bf['mean']['forward_mean_mm']:.3f} | {bf['mean']['ik_alpha_error']:.2f}"
                if bf
                else "– | – | –"
            )
            lines.append(f"| {partition} | {reach} | {best_txt} |")
        globals_first = [c for c in summary.configs if c["regions"] == 1 and c["order"] == 1]
        firsts = [c for c in summary.best_first_order.values() if c is not None]
        if globals_first and firsts:
            g1 = globals_first[0]
            b1 = min(firsts, key=lambda c: c["mean"]["ik_alpha_error"])
            lines += [
                "",
                f"One global first-order model: forward error {g1['mean']['forward_mean_mm']:.3f} mm, IK control error "
                f"{g1['mean']['ik_alpha_error']:.2f} steps — {g1['mean']['ik_alpha_error'] / b1['mean']['ik_alpha_error']:.1f}× "
                f"the IK error of the best first-order local models ({_name(b1)}).",
            ]
    lines += _overtaking_section(summary)
    hits = [
        r["selector_hit"]
        for r in result.rows
        if r["order"] > 1 and r.get("selector_hit") is not None
    ]
    if hits:
        lines += [
            "",
            f"Region selector (shape → region tree, used by higher-order IK): on held-out shapes it names the "
            f"region holding the sample's own α {100 * float(np.mean(hits)):.0f} % of the time "
            f"(mean over the {len(hits)} higher-order (configuration, fold) pairs with more than one region).",
        ]
    kmeans = [
        c
        for c in summary.configs
        if c["partition"] == "kmeans"
        and c["folds"] == folds
        and c["order"] in summary.select_orders
    ]
    if kmeans and best["partition"] != "kmeans":
        km = min(kmeans, key=lambda c: c["mean"][summary.select_by])
        ratio = km["mean"][summary.select_by] / best["mean"][summary.select_by]
        lines += [
            "",
            f"The best k-means configuration (the original work's partition) of "
            f"{_orders(summary.select_orders)} is {_name(km)} with {summary.select_by} "
            f"{km['mean'][summary.select_by]:.4g}; the selection is "
            + (f"{ratio:.2f}× better." if ratio >= 1 else f"{1 / ratio:.2f}× worse."),
        ]
    lines += [
        "",
        "## All configurations (mean ± std over folds)",
        "",
        "| partition | order | regions | target | folds | forward mean [mm] | forward p95 [mm] | IK control error [steps] | IK residual [mm] | fit [ms] | IK query [µs] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        _line(c)
        for c in sorted(
            summary.configs,
            key=lambda c: (c["partition"], c["target"], c["order"], c["regions"]),
        )
    ]
    if result.skipped:
        lines += ["", "## Skipped", ""]
        seen: set[tuple[str, int, int, str]] = set()
        for s in result.skipped:
            key = (s["partition"], s["order"], s["regions"], s["target"])
            if key not in seen:
                seen.add(key)
                lines.append(f"- {_name({**s, 'grid_shape': ''})}: {s['reason']}")
    lines += [
        "",
        "## Closed loop",
        "",
        "`softik evaluate` writes its closed-loop report of a bundle exported from this selection "
        "beside this one: [closed_loop.md](closed_loop.md).",
    ]
    return "\n".join(lines) + "\n"
