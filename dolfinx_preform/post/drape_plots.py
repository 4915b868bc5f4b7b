"""Pictures of a drape run: 3D renders (matplotlib), the shear-angle map, the punch force and
draw-in curves. Units: in, lbf, degrees."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .plots import Pictures

__all__ = [
    "drape_title",
    "draw_drape_pictures",
    "plot_drape_curves",
    "plot_shear_map",
    "plot_wrinkling_map",
    "render_drape",
]


def drape_title(case, status: str) -> str:
    """The pictures' title: the blank, its cell, the punch radius and the run's status."""
    spec = case.mesh.spec()
    return (
        f"drape {spec.length:g} × {spec.width:g} in, cell {spec.hx:.4g} in, punch radius "
        f"{case.tools.punch_radius:g} in: {status}"
    )


def draw_drape_pictures(
    history: Mapping,
    frames: Sequence[Mapping],
    radius: float,
    out: Path,
    title: str,
    no_levels: str = "the run reached no output level",
) -> Pictures:
    """A drape run's pictures into the directory ``out``: ``curves.png`` from the
    history (column -> array); from the output levels' ``frames``, ``drape.png`` and
    ``shear_map.png``, ``wrinkling_map.png`` (frames that carry the field) and
    ``shear_profile.png`` (frames that carry profiles; ``radius``: the punch's, in).
    Returns the files written, with a note for each level picture not drawn
    (``no_levels``: why there are no frames, if so). ``shear_profile.png`` gets no note:
    a run none of whose crossings touches the punch all round has none either."""
    from .shear_profile import plot_profiles

    out = Path(out)
    written = Pictures([plot_drape_curves(history, out / "curves.png", title=title)])
    if not frames:
        written.notes.append(f"drape.png, shear_map.png, wrinkling_map.png not drawn: {no_levels}")
        return written
    written.append(render_drape(frames, out / "drape.png", title=title))
    written.append(plot_shear_map(frames[-1], out / "shear_map.png", title=title))
    wr = frames[-1].get("wrinkling")  # frames restored from older checkpoints: none
    if wr is not None and np.isfinite(np.asarray(wr, float)).any():
        written.append(plot_wrinkling_map(frames[-1], out / "wrinkling_map.png", title))
    else:
        why = "its last output level carries no wrinkling (a checkpoint older than it)"
        written.notes.append(f"wrinkling_map.png not drawn: {why}")
    profile = plot_profiles(frames, radius, out / "shear_profile.png", title)
    if profile is not None:
        written.append(profile)
    return written


def render_drape(frames: Sequence[Mapping], path: Path, title: str = "") -> Path:
    """Oblique and top views of each frame (``x`` (nc, 4, 3) cyclic corners, ``values``
    shear angle per cell, NaN on shells without a crossing, drawn grey; ``penetration``),
    one row per frame, colour = shear angle.

    Drawn with matplotlib's 3D polygons, so it needs no OpenGL (Debian's VTK has no
    offscreen EGL)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    n = len(frames)
    vmax = max(float(np.nanmax(np.abs(f["values"]), initial=0.0)) for f in frames) or 1.0
    norm = colors.Normalize(0.0, vmax)
    cmap = matplotlib.colormaps["viridis"]
    fig = plt.figure(figsize=(12, 4.6 * n))
    for i, f in enumerate(frames):
        x = np.asarray(f["x"], float)
        vals = np.abs(np.asarray(f["values"], float))
        face = np.where(
            np.isfinite(vals)[:, None], cmap(norm(np.nan_to_num(vals))), (0.8, 0.8, 0.8, 1.0)
        )
        lo, hi = x.reshape(-1, 3).min(axis=0), x.reshape(-1, 3).max(axis=0)
        for j, (view, elev, azim) in enumerate((("oblique", 28, -60), ("top", 90, -90))):
            ax = fig.add_subplot(n, 2, 2 * i + j + 1, projection="3d")
            ax.add_collection3d(Poly3DCollection(x, facecolors=face, edgecolors="none"))
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_zlim(0.0, max(hi[2], 1e-3))
            ax.set_box_aspect((hi[0] - lo[0], hi[1] - lo[1], max(hi[2] - lo[2], 1e-3)))
            ax.view_init(elev=elev, azim=azim)
            ax.set_axis_off()
            ax.set_title(f"{view}, penetration {f['penetration']:g} in", fontsize=9)
    fig.colorbar(
        cm.ScalarMappable(norm=norm, cmap=cmap),
        ax=fig.axes,
        shrink=0.6,
        label="shear angle (deg); grey: no crossing",
    )
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def _plan_map(frame: Mapping, vals: np.ndarray, path: Path, label: str, title: str, **style):
    """One value per cell over the undeformed blank (plan view); NaN cells drawn grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    X = np.asarray(frame["X"], float)[:, :, :2]
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    ax.add_collection(PolyCollection(X, facecolors=(0.8, 0.8, 0.8, 1.0), edgecolors="none"))
    pc = PolyCollection(X, array=np.ma.masked_invalid(vals), edgecolors="none", **style)
    pc.set_clim(0.0, max(float(np.nanmax(vals, initial=0.0)), 1e-12))
    ax.add_collection(pc)
    ax.set_xlim(X[..., 0].min(), X[..., 0].max())
    ax.set_ylim(X[..., 1].min(), X[..., 1].max())
    ax.set_aspect("equal")
    ax.set_xlabel("x (in), undeformed blank")
    ax.set_ylabel("y (in)")
    fig.colorbar(pc, ax=ax, label=label)
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


def plot_shear_map(frame: Mapping, path: Path, title: str = "") -> Path:
    """The shear angle of each crossing on the undeformed blank (plan view; grey: a shell
    without a crossing)."""
    vals = np.abs(np.asarray(frame["values"], float))
    title = title or f"shear angle at {frame['penetration']:g} in"
    return _plan_map(frame, vals, path, "shear angle (deg)", title, cmap="viridis")


def plot_wrinkling_map(frame: Mapping, path: Path, title: str = "") -> Path:
    """The wrinkling field of each shell (deg, :meth:`~..cases.drape.Drape.wrinkling_field`)
    on the undeformed blank (plan view); grey where the shell is not free (on or next to
    a tool contact)."""
    vals = np.asarray(frame["wrinkling"], float)
    label = "wrinkling field (deg); grey: on or next to a tool"
    title = title or f"wrinkling at {frame['penetration']:g} in"
    return _plan_map(frame, vals, path, label, title, cmap="magma_r")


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

    from ..results import save_figure

    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
