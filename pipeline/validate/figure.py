"""``fig5.png``: validation error against the number of models, one line per order.

One column per partition. Top row: held-out forward error (mean per marker, mm); bottom row:
IK control error ‖α̂ − α‖ (steps). x is the number of regions on a log scale; each point is
the mean over folds and its bar spans ± one standard deviation across folds; configurations
not scored on every fold (a tree that stopped growing early in some fold) are left out. The dashed line
is the best global (one-region) model; first-order regions fitted to the spline are the red
line; each peer is a dotted reference line in the forward-error row (peers have no IK). Named after Figure 5 of the original learning-cube
study, which plotted the same comparison.
"""

from __future__ import annotations

import io

from pipeline.validate.summary import Summary

__all__ = ["fig5_png"]


def fig5_png(summary: Summary, title: str) -> bytes:
    """The figure for ``summary`` as PNG bytes (deterministic)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folds = max(c["folds"] for c in summary.configs)
    complete = [c for c in summary.configs if c["folds"] == folds]  # scored on every fold
    partitions = list(dict.fromkeys(c["partition"] for c in summary.configs))
    orders = sorted({c["order"] for c in summary.configs})
    rows = (
        ("forward_mean_mm", "forward error [mm]"),
        ("ik_alpha_error", "IK control error [steps]"),
    )
    fig, axes = plt.subplots(
        2, len(partitions), figsize=(3.6 * len(partitions), 6.0), squeeze=False, sharey="row"
    )
    colours = plt.get_cmap("viridis")
    for j, partition in enumerate(partitions):
        for i, (metric, label) in enumerate(rows):
            ax = axes[i, j]
            lines = [
                (
                    (partition, order, "samples"),
                    "o",
                    colours(n / max(len(orders) - 1, 1) * 0.85),
                    f"order {order}",
                )
                for n, order in enumerate(orders)
            ]
            lines.append(
                ((partition, 1, "spline"), "s", "tab:red", "order 1, fitted to the spline")
            )
            for key, marker, colour, name in lines:
                pts = sorted(
                    (c for c in complete if (c["partition"], c["order"], c["target"]) == key),
                    key=lambda c: c["regions"],
                )
                if not pts:
                    continue
                ax.errorbar(
                    [c["regions"] for c in pts],
                    [c["mean"][metric] for c in pts],
                    yerr=[c["std"][metric] for c in pts],
                    marker=marker,
                    markersize=3,
                    capsize=2,
                    linewidth=1.2,
                    color=colour,
                    label=name,
                )
            for n, peer in enumerate(summary.peers if i == 0 else ()):
                ax.axhline(
                    peer["mean"][metric],
                    color=("tab:orange", "tab:purple")[n % 2],
                    linestyle=":",
                    linewidth=1.2,
                    label=f"peer {peer['partition']}",
                )
            if summary.best_global is not None:
                ax.axhline(
                    summary.best_global["mean"][metric], color="0.4", linestyle="--", linewidth=0.8
                )
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.grid(True, which="both", linewidth=0.3)
            if i == 0:
                ax.set_title(partition)
            if i == 1:
                ax.set_xlabel("number of models (regions)")
            if j == 0:
                ax.set_ylabel(label)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()
