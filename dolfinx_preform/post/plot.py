"""Pictures of preforms (matplotlib, no display needed).

Colours used everywhere: + tows red, − tows blue, shells light grey, nodes on no tow
black squares.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import tags

__all__ = ["TOW_COLOURS", "plot_preform"]

TOW_COLOURS = {tags.TOW_PLUS: "#c0392b", tags.TOW_MINUS: "#2e6fb7"}


def plot_preform(
    nodes: np.ndarray,
    quads: np.ndarray,
    tows: np.ndarray,
    tow_family: np.ndarray,
    path: str | os.PathLike,
    title: str = "",
    zoom: float | None = 1.0,
) -> Path:
    """Write a PNG of a flat (or flattened: x, y are drawn) preform.

    Args:
        nodes: (N, 3) node coordinates (in).
        quads: (nq, 4) shell corner nodes, in cyclic order.
        tows: (nt, 2) tow segment end nodes; ``tow_family`` (nt,) their family tags.
        path: the PNG to write (written to a temp file, then renamed).
        title: figure title.
        zoom: side (in) of a close-up of the lower-left corner drawn beside the full view,
            showing the nodes; ``None`` for no close-up.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PolyCollection

    xy = nodes[:, :2]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = hi - lo
    ncols = 2 if zoom else 1
    widths = [span[0] / span[1], 1.0] if zoom else [1.0]
    fig, axes = plt.subplots(
        1,
        ncols,
        figsize=(4.2 * sum(widths) + 1.0, 5.2),
        gridspec_kw={"width_ratios": widths},
        squeeze=False,
    )
    on_tow = np.zeros(len(nodes), bool)
    on_tow[tows.ravel()] = True
    for k, ax in enumerate(axes[0]):
        close_up = k == 1
        lw_scale = 4.0 if close_up else 1.0
        ax.add_collection(
            PolyCollection(
                xy[quads], facecolors="#eeeeee", edgecolors="#9a9a9a", linewidths=0.15 * lw_scale
            )
        )
        for family, colour in TOW_COLOURS.items():
            segs = xy[tows[tow_family == family]]
            label = f"{tags.TOW_NAMES[family]} ({len(segs)})"
            ax.add_collection(
                LineCollection(segs, colors=colour, linewidths=0.35 * lw_scale, label=label)
            )
        if close_up:
            ax.plot(*xy[on_tow].T, "o", ms=2.5, color="#333333", label="tow nodes")
            ax.set_xlim(lo[0] - 0.02 * zoom, lo[0] + zoom)
            ax.set_ylim(lo[1] - 0.02 * zoom, lo[1] + zoom)
            ax.set_title(
                f"lower-left {zoom:g} × {zoom:g} in:\nno node is shared by two tows", fontsize=10
            )
        else:
            if np.any(~on_tow):
                ax.plot(*xy[~on_tow].T, "ks", ms=5, label="nodes on no tow")
            pad = 0.02 * span.max()
            ax.set_xlim(lo[0] - pad, hi[0] + pad)
            ax.set_ylim(lo[1] - pad, hi[1] + pad)
            ax.set_title(title or "preform")
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x (in), load axis")
        ax.set_ylabel("y (in)")
    fig.tight_layout()
    from ..results import save_figure

    try:
        return save_figure(fig, path, dpi=200, bbox_inches="tight")
    finally:
        plt.close(fig)
