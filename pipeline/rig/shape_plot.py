"""Pictures of solved finger shapes: a side view (x–z) and a front view (y–z, from −y).

The finger is drawn as its centreline projected into each view with the body's outline (±
radius across the projected centreline) and its markers as short bars along their bitmaps' x
axes (and a dot at the centre, for a bar seen end-on), so a reader sees bend, sag and where the cameras look, whether the finger bends in the
x–z plane (two tendons on d1) or in 3-D (params-three.toml). Matplotlib with the Agg backend;
written atomically as PNG.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from pipeline._io import atomic_path
from pipeline.rig.state import FingerState

__all__ = ["plot_shapes"]


def _outline(u: np.ndarray, z: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, ...]:
    """The two edges of a tube of ``radius`` about the plane curve (u, z) [mm], each (K,) arrays."""
    du, dz = np.gradient(u), np.gradient(z)
    norm = np.hypot(du, dz)
    norm[norm == 0] = 1.0
    nu, nz = -dz / norm, du / norm
    return u + radius * nu, z + radius * nz, u - radius * nu, z - radius * nz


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
        p, rad = st.positions * 1e3, st.radius * 1e3
        label = labels[k] if labels else f"α = ({', '.join(str(int(a)) for a in st.alpha)})"
        for ax, axis in ((side, 0), (front, 1)):  # x–z and y–z
            ax.plot(p[:, axis], p[:, 2], color=c, lw=1.5, label=label if axis == 0 else None)
            u0, z0, u1, z1 = _outline(p[:, axis], p[:, 2], rad)
            ax.plot(u0, z0, color=c, lw=0.6, alpha=0.6)
            ax.plot(u1, z1, color=c, lw=0.6, alpha=0.6)
            for m in st.markers:
                ctr, half = m.center * 1e3, 0.5 * m.size * 1e3 * m.x_axis
                ax.plot(
                    [ctr[axis] - half[axis], ctr[axis] + half[axis]],
                    [ctr[2] - half[2], ctr[2] + half[2]],
                    color="k",
                    lw=2.5,
                )
                ax.plot([ctr[axis]], [ctr[2]], "ks", ms=3)  # seen edge-on, a bar has no length
    for ax, xlab in ((side, "x [mm]"), (front, "y [mm]")):
        ax.set_xlabel(xlab)
        ax.set_ylabel("z [mm]")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        if cube_side is not None:
            ax.axhline(cube_side * 1e3, color="0.4", lw=3)
    side.set_title("side view (x–z)")
    front.set_title("front view (y–z), from -y")
    side.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.13), ncol=3, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
