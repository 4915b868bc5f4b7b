"""Pictures of a drape run: 3D renders (pyvista, offscreen), the shear-angle map, the punch
force and draw-in curves. Units: in, lbf, degrees."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["plot_drape_curves", "plot_shear_map", "render_drape"]


def _pyvista():
    os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
    import pyvista as pv

    pv.OFF_SCREEN = True
    return pv


def render_drape(frames: Sequence[Mapping], path: Path, title: str = "") -> Path:
    """Oblique and top views of each frame (``x`` (nc, 4, 3) cyclic corners, ``values``
    shear angle per cell, ``penetration``), one row per frame, colour = shear angle."""
    pv = _pyvista()
    n = len(frames)
    plotter = pv.Plotter(shape=(n, 2), off_screen=True, window_size=(1200, 520 * n))
    vmax = max(float(np.nanmax(np.abs(f["values"]))) for f in frames) or 1.0
    for i, f in enumerate(frames):
        x = np.asarray(f["x"], float)
        nc = len(x)
        pts = x.reshape(-1, 3)
        faces = np.hstack([np.full((nc, 1), 4), np.arange(4 * nc).reshape(nc, 4)]).ravel()
        grid = pv.PolyData(pts, faces)
        grid.cell_data["shear angle (deg)"] = np.abs(f["values"])  # NaN: no crossing
        for j, view in enumerate(("oblique", "top")):
            plotter.subplot(i, j)
            plotter.add_mesh(
                grid.copy(),
                scalars="shear angle (deg)",
                clim=(0.0, vmax),
                cmap="viridis",
                show_edges=False,
                nan_color="lightgrey",
                scalar_bar_args={"title": "shear angle (deg)"} if j == 1 else None,
                show_scalar_bar=j == 1,
            )
            plotter.add_text(f"{view}, penetration {f['penetration']:g} in", font_size=10)
            if view == "top":
                plotter.view_xy()
            else:
                plotter.view_isometric()
                plotter.camera.elevation = -10
    if title:
        plotter.subplot(0, 0)
        plotter.add_text(title, position="upper_right", font_size=8)
    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp.png")
    plotter.screenshot(str(tmp))
    plotter.close()
    os.replace(tmp, path)
    return path


def plot_shear_map(frame: Mapping, path: Path, title: str = "") -> Path:
    """The shear angle of each crossing on the undeformed blank (plan view)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    X = np.asarray(frame["X"], float)[:, :, :2]
    vals = np.abs(np.asarray(frame["values"], float))
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    pc = PolyCollection(X, array=np.ma.masked_invalid(vals), cmap="viridis", edgecolors="none")
    ax.add_collection(pc)
    ax.set_xlim(X[..., 0].min(), X[..., 0].max())
    ax.set_ylim(X[..., 1].min(), X[..., 1].max())
    ax.set_aspect("equal")
    ax.set_xlabel("x (in), undeformed blank")
    ax.set_ylabel("y (in)")
    fig.colorbar(pc, ax=ax, label="shear angle (deg)")
    ax.set_title(title or f"shear angle at {frame['penetration']:g} in", fontsize=9)
    return _save(fig, path)


def plot_drape_curves(history: Mapping, path: Path, title: str = "") -> Path:
    """Punch force, draw-in and energies against the punch travel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = np.asarray(history["penetration"], float)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    axes[0].plot(d, history["punch_force"], "-", color="C0")
    axes[0].set_ylabel("punch force (lbf)")
    for key, label in (
        ("drawin_edge", "edge midpoints"),
        ("drawin_corner_tow", "corners on tows"),
        ("drawin_corner_free", "corners off the tows"),
    ):
        axes[1].plot(d, history[key], "-", label=label)
    axes[1].set_ylabel("draw-in (in)")
    axes[1].legend(fontsize=8)
    for key, label in (
        ("punch_work", "punch work"),
        ("kinetic_energy", "kinetic energy"),
        ("dissipated_energy", "dissipated (backward Euler)"),
    ):
        axes[2].semilogy(d, np.maximum(np.asarray(history[key], float), 1e-30), label=label)
    axes[2].set_ylabel("energy (lbf·in)")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.set_xlabel("punch penetration (in)")
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path) -> Path:
    import matplotlib.pyplot as plt

    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path
