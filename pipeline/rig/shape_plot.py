"""Pictures of solved finger shapes: a side view (x–z, the bending plane) and a front view (y–z).

The finger is drawn as its centreline with the body's outline (± radius along d1 in the side
view) and its markers as short bars across their faces, so a reader sees bend, sag and where
the cameras look. Matplotlib with the Agg backend; written atomically as PNG.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from pipeline._io import atomic_path
from pipeline.rig.state import FingerState

__all__ = ["plot_shapes"]


def plot_shapes(
    states: Sequence[FingerState],
    path: str | os.PathLike[str],
    title: str = "",
    cube_side: float | None = None,
    labels: Sequence[str] | None = None,
) -> None:
    """Draw finger shapes side by side in the cube frame and save them as a PNG.

    Args:
        states: Solved shapes to overlay.
        path: PNG file to write.
        title: Figure title.
        cube_side: Draw the cube's ceiling at this height [m] when given.
        labels: Legend entry of each state (default: its alpha).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (side, front) = plt.subplots(
        1, 2, figsize=(10, 6.5), gridspec_kw={"width_ratios": [2.2, 1]}
    )
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(states), 1)))
    for k, st in enumerate(states):
        c = colours[k]
        p, d1 = st.positions * 1e3, st.rotations[:, :, 0]
        rad = st.radius[:, None] * 1e3
        label = labels[k] if labels else f"α = ({', '.join(str(int(a)) for a in st.alpha)})"
        side.plot(p[:, 0], p[:, 2], color=c, lw=1.5, label=label)
        for sign in (-1.0, 1.0):
            edge = p + sign * rad * d1
            side.plot(edge[:, 0], edge[:, 2], color=c, lw=0.6, alpha=0.6)
            front.plot(p[:, 1] + sign * st.radius * 1e3, p[:, 2], color=c, lw=0.6, alpha=0.6)
        front.plot(p[:, 1], p[:, 2], color=c, lw=1.5)
        for m in st.markers:
            ctr, half = m.center * 1e3, 0.5 * m.size * 1e3 * m.x_axis
            side.plot(
                [ctr[0] - half[0], ctr[0] + half[0]],
                [ctr[2] - half[2], ctr[2] + half[2]],
                color="k",
                lw=2.5,
            )
            front.plot([ctr[1]], [ctr[2]], "ks", ms=3)
    for ax, xlab in ((side, "x [mm]"), (front, "y [mm]")):
        ax.set_xlabel(xlab)
        ax.set_ylabel("z [mm]")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        if cube_side is not None:
            ax.axhline(cube_side * 1e3, color="0.4", lw=3)
    side.set_title("side view (bending plane)")
    front.set_title("front view, from -y")
    side.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.13), ncol=3, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
