"""``softik validate``: k-fold cross-validation of a shape table → reports and the selection."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli import _common, app


def _select_orders(text: str | None) -> tuple[int, ...] | None:
    """``--select-orders``: None (the table's), () for ``any``, else the orders listed."""
    if text is None:
        return None
    if text.strip().lower() == "any":
        return ()
    return tuple(_common.parse_ints(text, "--select-orders"))


@app.command("validate")
def validate(
    table: Annotated[Path, typer.Argument(help="Shape table, e.g. data/shapes/finger.parquet.")],
    out: Annotated[Path, typer.Option("--out", help="Report folder, e.g. reports/finger/.")],
    folds: Annotated[
        int | None, typer.Option("--folds", help="Number of folds (default [validate] folds).")
    ] = None,
    orders: Annotated[str | None, typer.Option("--orders", help="Orders, like 1-5 or 1,5.")] = None,
    regions: Annotated[
        str | None, typer.Option("--regions", help="Numbers of regions, like 1,9,43.")
    ] = None,
    partition: Annotated[
        str | None, typer.Option("--partition", help="Partitions, like grid,kmeans,tree.")
    ] = None,
    selected: Annotated[
        Path | None,
        typer.Option(
            "--selected",
            help="Where to write the chosen configuration (default models/NAME.selected.json for NAME.parquet; models/selected.json for default.parquet).",
        ),
    ] = None,
    select_orders: Annotated[
        str | None,
        typer.Option(
            "--select-orders",
            help="Orders the selection may pick, like 1 or 1,2; 'any' for every order (default [validate] select_orders).",
        ),
    ] = None,
    scheduler: Annotated[str | None, _common.scheduler_option("the folds")] = None,
    quiet: _common.Quiet = False,
) -> None:
    """Cross-validate order × number of regions × partition; write cv.csv, fig5.png, report.md."""
    from pipeline.table import read_metadata
    from pipeline.validate import validate_file

    p = _common.params()
    config, selection = p.validate_config(
        folds=folds,
        orders=tuple(_common.parse_ints(orders, "--orders")) if orders else None,
        partitions=tuple(s.strip() for s in partition.split(",") if s.strip())
        if partition
        else None,
        regions=tuple(_common.parse_ints(regions, "--regions")) if regions else None,
        select_orders=_select_orders(select_orders),
    )
    selection.allowed(config.orders)  # fails here, before the progress bar
    read_metadata(table)  # a missing or foreign table fails here, before the progress bar
    compute = p.compute_config(scheduler)
    workers, cluster = compute.workers, compute.cluster
    from pipeline._progress import progress_bar

    where = "" if cluster is None else f" on {cluster.address}"
    with progress_bar(quiet) as bar:
        result = validate_file(
            table,
            out,
            config,
            selected=selected,
            selection=selection,
            workers=workers,
            progress=bar.counter(f"cross-validating{where}"),
            cluster=cluster,
        )
    if result.up_to_date:
        typer.echo(f"{out} is up to date")
        return
    s = result.summary
    assert s is not None
    b = s.best
    typer.echo(
        f"{result.rows} (configuration, fold) scores in {result.seconds:.1f} s "
        f"{f'on {result.workers} workers' if cluster is None else f'on the Dask cluster at {cluster.address}'}"
        f" ({result.skipped} skipped); wrote {out}/cv.csv, fig5.png, report.md and {result.selected}"
    )
    orders = ", ".join(map(str, s.select_orders))
    typer.echo(
        f"selected from order(s) {orders}: {b['partition']}, order {b['order']}, {b['regions']} regions"
        f"{', fitted to the spline' if b['target'] == 'spline' else ''} — forward "
        f"{b['mean']['forward_mean_mm']:.3f} mm, IK {b['mean']['ik_alpha_error']:.2f} steps"
    )
    if s.best_any_order is not b:
        t = s.best_any_order
        typer.echo(
            f"best over every order: {t['partition']}, order {t['order']}, {t['regions']} regions — "
            f"forward {t['mean']['forward_mean_mm']:.3f} mm, IK query {t['mean']['ik_query_s'] * 1e6:.0f} µs "
            f"against {b['mean']['ik_query_s'] * 1e6:.0f} µs ([validate] select_orders picks the orders)"
        )
    if s.best_global is not None:
        g = s.best_global
        typer.echo(
            f"best global: order {g['order']} — forward {g['mean']['forward_mean_mm']:.3f} mm"
        )
    for name, cross in s.crossover.items():
        reach = f"{cross['regions']} regions" if cross else "not reached"
        typer.echo(f"first-order {name} reaches it at: {reach}")
    if s.best_peer is not None:
        peers = ", ".join(
            f"{c['partition']} {c['mean']['forward_mean_mm']:.3f} mm" for c in s.peers
        )
        ref = s.best_peer["mean"]["forward_mean_mm"]
        gap = b["mean"]["forward_mean_mm"] - ref
        typer.echo(
            f"peers (forward error, same folds): {peers}; the selection is "
            + (
                f"ahead of the best ({s.best_peer['partition']}) by {-gap:.3f} mm"
                if gap <= 0
                else f"behind the best ({s.best_peer['partition']}) by {gap:.3f} mm "
                f"({100 * gap / ref:.1f} %)"
            )
        )
