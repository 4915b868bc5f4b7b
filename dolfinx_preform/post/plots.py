"""Result pictures of runs: curves and deformed shapes (numpy + matplotlib, no DOLFINx).

Every function takes plain arrays (gathered on rank 0), writes one PNG atomically
(:func:`~dolfinx_preform.results.save_figure`) and returns its path. The
figures are built on :class:`matplotlib.figure.Figure` directly, rendered by the Agg
canvas: no pyplot, so no global backend switch, no display and nothing left open.

Conventions (as :mod:`dolfinx_preform.post.plot`): + tows red, − tows blue
(:data:`~dolfinx_preform.post.plot.TOW_COLOURS`), cells without a value (plain shells, no
crossing) light grey; inch, lbf, degrees; elongations are fractions in the histories and
drawn in %.

Histories are mappings of equally long 1-D arrays, e.g. ``{"elongation": …, "force": …,
"center_half_angle": …}`` (fraction, lbf, deg).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .. import tags
from ..exceptions import InputError
from .plot import TOW_COLOURS
from .theory import pin_jointed_half_angle, pin_jointed_lock_elongation

__all__ = [
    "plot_center_angle",
    "plot_deformed",
    "plot_deformed_series",
    "plot_force_elongation",
    "plot_study",
]

NAN_COLOUR = "#d9d9d9"
UNDEFORMED_COLOUR = "#7f7f7f"
THESIS_JAMMING_BAND = (15.0, 20.0)  # deg, half angle: the thesis' observed final jamming
DPI = 200

# History key -> (axis label, scale from stored to drawn value).
_QUANTITIES = {
    "elongation": ("elongation (%)", 100.0),
    "force": ("axial force (lbf)", 1.0),
    "center_half_angle": ("centre half fiber angle (deg)", 1.0),
    "center_full_angle": ("centre full fiber angle (deg)", 1.0),
    "displacement": ("end displacement (in)", 1.0),
    "time": ("time (s)", 1.0),
    "step": ("load step", 1.0),
    "newton_iterations": ("Newton iterations", 1.0),
}
# Curves drawn over the run's own curve (references, study runs), cycled.
_LINE_COLOURS = ["#e67e22", "#27ae60", "#8e44ad", "#16a085", "#7f8c8d", "#d35400", "#2c3e50"]


def _figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


class Pictures(list):
    """The pictures a drawing function wrote (a list of Paths), and ``notes``: one line
    for each picture it could not draw, saying why (``preform plot`` prints them)."""

    def __init__(self, paths=(), notes=()):
        super().__init__(paths)
        self.notes = list(notes)


def _save(fig, path) -> Path:
    from ..results import save_figure

    # bbox_inches="tight": nothing clipped, even where equal aspect moves an axes.
    return save_figure(fig, path, dpi=DPI, bbox_inches="tight", pad_inches=0.08)


def _column(history: Mapping, key: str, field: str) -> np.ndarray:
    if key not in history:
        raise InputError(field, f"has no {key!r} column: must hold {key!r}")
    a = np.asarray(history[key], dtype=float)
    if a.ndim != 1:
        raise InputError(f"{field}[{key!r}]", f"shape {a.shape}: must be 1-D")
    return a


def _xy(history: Mapping, x: str, y: str, field: str) -> tuple[np.ndarray, np.ndarray]:
    """The (x, y) columns of a history, scaled for drawing (elongation in %)."""
    xs, ys = _column(history, x, field), _column(history, y, field)
    if len(xs) != len(ys):
        raise InputError(field, f"{x!r} has {len(xs)} values, {y!r} {len(ys)}: must be equal")
    return xs * _QUANTITIES.get(x, ("", 1.0))[1], ys * _QUANTITIES.get(y, ("", 1.0))[1]


def _curve(curve, x: str, y: str, field: str) -> tuple[np.ndarray, np.ndarray]:
    """A reference curve: a history mapping, or an (n, 2) array of columns (x, y) unscaled."""
    if isinstance(curve, Mapping):
        return _xy(curve, x, y, field)
    a = np.asarray(curve, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2:
        raise InputError(
            field, f"shape {a.shape}: must be a mapping with {x!r}, {y!r} or an (n, 2) array"
        )
    return _xy({x: a[:, 0], y: a[:, 1]}, x, y, field)


def _markers(n: int) -> dict:
    # Markers show the load steps while they are few enough to tell apart.
    return {"marker": "o", "ms": 3.0} if n <= 60 else {}


def _finish_axes(ax, title: str, legend: bool) -> None:
    ax.grid(True, color="#dddddd", lw=0.6)
    ax.set_axisbelow(True)
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(fontsize=8, framealpha=0.9)


def plot_force_elongation(
    history: Mapping[str, np.ndarray],
    path: str | os.PathLike,
    *,
    title: str = "",
    reference: Mapping[str, np.ndarray | Mapping[str, np.ndarray]] | None = None,
    label: str = "implicit (dolfinx_preform)",
) -> Path:
    """Axial force (lbf) against elongation (%) of a bias-extension run.

    Args:
        history: ``history["elongation"]`` (fraction) and ``history["force"]`` (lbf).
        path: the PNG to write.
        title: axes title.
        reference: curves to overlay, by legend label (e.g. ``{"explicit": …,
            "experiment": …}``); each a history mapping with ``"elongation"`` (fraction) and
            ``"force"`` (lbf), or an (n, 2) array of those two columns. Empty: none.
        label: legend label of ``history``'s curve (a legend is drawn when there are
            references).
    """
    reference = reference or {}
    e, f = _xy(history, "elongation", "force", "history")
    fig = _figure((6.4, 4.4))
    ax = fig.add_subplot()
    ax.plot(e, f, color="#222222", lw=1.6, label=label, zorder=3, **_markers(len(e)))
    for k, (name, curve) in enumerate(reference.items()):
        re, rf = _curve(curve, "elongation", "force", f"reference[{name!r}]")
        colour = _LINE_COLOURS[k % len(_LINE_COLOURS)]
        ax.plot(re, rf, color=colour, lw=1.3, label=name, **_markers(len(re)))
    ax.set_xlabel(_QUANTITIES["elongation"][0])
    ax.set_ylabel(_QUANTITIES["force"][0])
    ax.set_xlim(left=0.0)
    _finish_axes(ax, title, legend=bool(reference))
    return _save(fig, path)


def plot_center_angle(
    history: Mapping[str, np.ndarray],
    path: str | os.PathLike,
    *,
    length: float = 16.0,
    width: float = 8.0,
    initial_half_angle: float = 45.0,
    title: str = "",
    jamming_half_angles: Sequence[float] = (),
    label: str = "run (centre crossing)",
) -> Path:
    """Centre half fiber angle (deg) against elongation (%), with the pin-jointed theory.

    Draws ``history["center_half_angle"]`` (deg) against ``history["elongation"]``
    (fraction); the ideal pin-jointed zone III angle of
    :func:`~dolfinx_preform.post.theory.pin_jointed_half_angle` for this specimen
    (``length`` × ``width`` in, ±``initial_half_angle``) dashed up to its lock; horizontal
    lines at ``jamming_half_angles`` (deg), labelled stage 2, stage 3, … in order (e.g. the
    transition medium's thresholds, 26.8° and 18.5°); and the thesis' observed final
    jamming band, 15–20° half angle, shaded.
    """
    e, theta = _xy(history, "elongation", "center_half_angle", "history")
    lock = pin_jointed_lock_elongation(length, width, initial_half_angle)
    e_theory = np.linspace(0.0, lock, 400)
    theta_theory = pin_jointed_half_angle(e_theory, length, width, initial_half_angle)
    theta_theory[-1] = 0.0  # exactly at the lock (round-off leaves ~1e-6 deg)

    fig = _figure((6.4, 4.6))
    ax = fig.add_subplot()
    band = THESIS_JAMMING_BAND
    ax.axhspan(*band, color="#f4d03f", alpha=0.22, lw=0, label="thesis: final jamming, 15–20°")
    for k, a in enumerate(jamming_half_angles):
        ax.axhline(a, color="#7f8c8d", ls=":", lw=1.1, zorder=1)
        ax.annotate(
            f"stage {k + 2}: {a:.1f}°",
            (1.0, a),
            xycoords=("axes fraction", "data"),
            xytext=(-4, 3),
            textcoords="offset points",
            ha="right",
            va="bottom",
            fontsize=8,
            color="#555555",
        )
    ax.plot(
        100.0 * e_theory,
        theta_theory,
        color="#2e6fb7",
        ls="--",
        lw=1.3,
        label=f"pin-jointed theory (locks at {100.0 * lock:.1f} %)",
    )
    ax.plot(100.0 * lock, 0.0, "x", color="#2e6fb7", ms=6, mew=1.5, clip_on=False, zorder=4)
    ax.plot(e, theta, color="#222222", lw=1.6, label=label, zorder=3, **_markers(len(e)))
    finite_e = e[np.isfinite(e)]
    x_max = max(100.0 * lock, float(finite_e.max()) if finite_e.size else 0.0)
    ax.set_xlim(0.0, 1.05 * x_max)
    finite_t = theta[np.isfinite(theta)]
    y_top = max(initial_half_angle, float(finite_t.max()) if finite_t.size else 0.0)
    ax.set_ylim(0.0, y_top + 3.0)
    ax.set_xlabel(_QUANTITIES["elongation"][0])
    ax.set_ylabel("centre half fiber angle (deg)")
    _finish_axes(ax, title, legend=False)
    ax.legend(fontsize=8, framealpha=0.9, loc="lower left")
    return _save(fig, path)


# --- deformed shapes ---------------------------------------------------------------------


def _nodes_xy(a, field: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise InputError(field, f"shape {a.shape}: must be (N, 2) or (N, 3) coordinates")
    return a[:, :2]


def _quads(quads, num_nodes: int) -> np.ndarray:
    q = np.asarray(quads)
    if q.ndim != 2 or q.shape[1] != 4 or not np.issubdtype(q.dtype, np.integer):
        raise InputError("quads", f"shape {q.shape}, dtype {q.dtype}: must be (nq, 4) integers")
    if q.size and (q.min() < 0 or q.max() >= num_nodes):
        raise InputError("quads", f"node indices must be in [0, {num_nodes})")
    return q


def _values(values, nq: int, field: str) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if v.shape != (nq,):
        raise InputError(field, f"shape {v.shape}: must be ({nq},), one value per quad")
    return v


def _boundary_edges(quads: np.ndarray) -> np.ndarray:
    """(ne, 2) node pairs of the edges used by one quad only: the outline of the mesh."""
    edges = np.stack([quads, np.roll(quads, -1, axis=1)], axis=-1).reshape(-1, 2)
    key = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return edges[counts[inverse.ravel()] == 1]


def _limits(*xys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = np.concatenate([xy[np.all(np.isfinite(xy), axis=1)] for xy in xys])
    if pts.size == 0:
        return np.zeros(2), np.ones(2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.03 * max(float((hi - lo).max()), 1e-12)
    return lo - pad, hi + pad


def _norm(values: Sequence[np.ndarray], vmin, vmax):
    from matplotlib.colors import Normalize

    finite = np.concatenate([v[np.isfinite(v)] for v in values])
    lo = float(finite.min()) if vmin is None and finite.size else vmin
    hi = float(finite.max()) if vmax is None and finite.size else vmax
    lo = 0.0 if lo is None else lo
    hi = lo + 1.0 if hi is None else hi
    return Normalize(vmin=lo, vmax=hi)


class _Mesh:
    """What the deformed panels share: connectivity, tows, the undeformed outline."""

    def __init__(self, quads, num_nodes, tows, tow_family, undeformed_xy):
        self.quads = _quads(quads, num_nodes)
        self.tows = None if tows is None else np.asarray(tows)
        if self.tows is not None and (self.tows.ndim != 2 or self.tows.shape[1] != 2):
            raise InputError("tows", f"shape {self.tows.shape}: must be (nt, 2) node indices")
        self.tow_family = None if tow_family is None else np.asarray(tow_family)
        if self.tow_family is not None and (
            self.tows is None or self.tow_family.shape != (len(self.tows),)
        ):
            raise InputError("tow_family", "must be given with tows, one family tag per tow")
        self.outline = self.undeformed_xy = None
        if undeformed_xy is not None:
            xy0 = _nodes_xy(undeformed_xy, "undeformed_xy")
            if len(xy0) != num_nodes:
                raise InputError("undeformed_xy", f"{len(xy0)} nodes: must be {num_nodes}")
            self.undeformed_xy = xy0
            self.outline = xy0[_boundary_edges(self.quads)]

    def draw(self, ax, xy: np.ndarray, values: np.ndarray, norm, cmap, panel_width_in: float):
        """Draw one panel; returns the mappable for the colour bar and legend handles."""
        from matplotlib.collections import LineCollection, PolyCollection
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles = []
        nan = np.isnan(values)
        polys = xy[self.quads]
        edge = {"edgecolors": "#00000022", "linewidths": 0.1}
        if nan.any():
            ax.add_collection(PolyCollection(polys[nan], facecolors=NAN_COLOUR, **edge))
            handles.append(Patch(facecolor=NAN_COLOUR, label="no crossing (no value)"))
        cells = PolyCollection(polys[~nan], cmap=cmap, norm=norm, **edge)
        cells.set_array(values[~nan])
        ax.add_collection(cells)
        if self.outline is not None:
            ax.add_collection(
                LineCollection(self.outline, colors=UNDEFORMED_COLOUR, linewidths=0.8, ls="--")
            )
            handles.append(Line2D([], [], color=UNDEFORMED_COLOUR, ls="--", label="undeformed"))
        if self.tows is not None and len(self.tows):
            segs = xy[self.tows]
            lw = self._tow_width(segs, ax, panel_width_in)
            families = (
                [(None, "#333333", "tows")]
                if self.tow_family is None
                else [(f, c, f"{tags.TOW_NAMES[f]}") for f, c in TOW_COLOURS.items()]
            )
            for family, colour, name in families:
                sel = segs if family is None else segs[self.tow_family == family]
                if len(sel):
                    ax.add_collection(LineCollection(sel, colors=colour, linewidths=lw, alpha=0.85))
                    handles.append(Line2D([], [], color=colour, lw=1.2, label=name))
        ax.set_aspect("equal")
        ax.set_xlabel("x (in), load axis")
        ax.set_ylabel("y (in)")
        return cells, handles

    @staticmethod
    def _tow_width(segs, ax, panel_width_in) -> float:
        # Thin against a cell: 1/20 of a typical segment's drawn length, in points.
        seg_len = float(np.nanmedian(np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1)))
        x0, x1 = ax.get_xlim()
        pts_per_in = 72.0 * panel_width_in / max(x1 - x0, 1e-12)
        return float(np.clip(0.05 * seg_len * pts_per_in, 0.25, 1.5))


def _panel_size(lo, hi, max_width=8.0, max_height=6.0) -> tuple[float, float]:
    span = np.maximum(hi - lo, 1e-12)
    w = min(max_width, max_height * span[0] / span[1])
    return w, w * span[1] / span[0]


def plot_deformed(
    nodes_xy: np.ndarray,
    quads: np.ndarray,
    values: np.ndarray,
    path: str | os.PathLike,
    *,
    tows: np.ndarray | None = None,
    tow_family: np.ndarray | None = None,
    label: str = "",
    title: str = "",
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    undeformed_xy: np.ndarray | None = None,
) -> Path:
    """The deformed preform in the x–y plane, shells coloured by a value per quad.

    Args:
        nodes_xy: (N, 2) or (N, 3) current node coordinates (in); x, y are drawn.
        quads: (nq, 4) shell corner nodes in cyclic order.
        values: (nq,) value per quad (e.g. the half fiber angle, deg); NaN cells (plain
            shells, no crossing) light grey.
        path: the PNG to write.
        tows: (nt, 2) tow segment end nodes (indices into ``nodes_xy``), drawn thinly on
            top; ``tow_family`` (nt,) their family tags (``tags.TOW_PLUS`` red,
            ``tags.TOW_MINUS`` blue); without it all tows are dark grey.
        label: colour bar label (with units).
        title: axes title.
        cmap, vmin, vmax: colour map and its range (default: the finite values' range).
        undeformed_xy: (N, 2|3) reference coordinates: their outline drawn faintly dashed.
    """
    xy = _nodes_xy(nodes_xy, "nodes_xy")
    mesh = _Mesh(quads, len(xy), tows, tow_family, undeformed_xy)
    v = _values(values, len(mesh.quads), "values")
    norm = _norm([v], vmin, vmax)
    lo, hi = _limits(xy, *([] if mesh.undeformed_xy is None else [mesh.undeformed_xy]))
    w, h = _panel_size(lo, hi)
    wide = w >= h
    fig = _figure((w + (1.0 if wide else 2.0), h + (2.0 if wide else 1.0)))
    ax = fig.add_subplot()
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    cells, handles = mesh.draw(ax, xy, v, norm, cmap, w)
    fig.colorbar(
        cells, ax=ax, label=label, location="bottom" if wide else "right", shrink=0.7, aspect=35
    )
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=8, frameon=False)
    if title:
        ax.set_title(title)
    return _save(fig, path)


def _elongation_title(frame: Mapping, k: int) -> str:
    e = frame.get("elongation")
    if e is None or not np.isfinite(float(e)):
        return f"frame {k}"
    return f"{100.0 * float(e):.4g} % elongation"


def plot_deformed_series(
    frames: Sequence[Mapping],
    path: str | os.PathLike,
    *,
    quads: np.ndarray,
    tows: np.ndarray | None = None,
    tow_family: np.ndarray | None = None,
    label: str = "",
    title: str = "",
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    undeformed_xy: np.ndarray | None = None,
    ncols: int | None = None,
) -> Path:
    """A grid of deformed shapes (e.g. at 10, 15, 20, 25 %) on one colour scale.

    Args:
        frames: one mapping per panel, with ``"nodes_xy"`` ((N, 2|3) current coordinates,
            in), ``"values"`` ((nq,) per quad, NaN light grey) and ``"elongation"``
            (fraction, titles the panel).
        path: the PNG to write.
        quads, tows, tow_family, undeformed_xy: shared by all frames, as in
            :func:`plot_deformed`.
        label, cmap, vmin, vmax: the one colour bar (default range: over all frames).
        title: figure title.
        ncols: panels per row (default 2, or 1 for a single frame).

    All panels share the same axis limits, so the specimens' growth is seen to scale.
    """
    if not frames:
        raise InputError("frames", "empty: must hold at least one frame")
    xys = [_nodes_xy(f["nodes_xy"], f"frames[{k}]['nodes_xy']") for k, f in enumerate(frames)]
    num_nodes = len(xys[0])
    for k, xy in enumerate(xys):
        if len(xy) != num_nodes:
            raise InputError(f"frames[{k}]['nodes_xy']", f"{len(xy)} nodes: must be {num_nodes}")
    mesh = _Mesh(quads, num_nodes, tows, tow_family, undeformed_xy)
    vals = [
        _values(f["values"], len(mesh.quads), f"frames[{k}]['values']")
        for k, f in enumerate(frames)
    ]
    norm = _norm(vals, vmin, vmax)
    extra = [] if mesh.undeformed_xy is None else [mesh.undeformed_xy]
    lo, hi = _limits(*xys, *extra)

    n = len(frames)
    ncols = min(n, 2) if ncols is None else max(1, min(int(ncols), n))
    nrows = -(-n // ncols)
    w, h = _panel_size(lo, hi, max_width=5.5, max_height=4.5)
    fig = _figure((ncols * (w + 0.8), nrows * (h + 0.8) + 1.6))
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
    handles, cells = [], None
    for k, ax in enumerate(axes.ravel()):
        if k >= n:
            ax.set_visible(False)
            continue
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        cells, handles = mesh.draw(ax, xys[k], vals[k], norm, cmap, w)
        ax.set_title(_elongation_title(frames[k], k), fontsize=10)
        col = k % ncols
        # x labels on the lowest panel of each column (the grid's last row may be short)
        if k + ncols < n:
            ax.tick_params(labelbottom=False)
            ax.set_xlabel("")
        else:
            ax.tick_params(labelbottom=True)
        if col > 0:
            ax.tick_params(labelleft=False)
            ax.set_ylabel("")
    visible = [ax for ax in axes.ravel()[:n]]
    fig.colorbar(cells, ax=visible, label=label, location="bottom", shrink=0.6, aspect=40)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_study(
    histories: Mapping[str, Mapping[str, np.ndarray]],
    path: str | os.PathLike,
    x: str = "elongation",
    y: str = "force",
    *,
    title: str = "",
    xlabel: str | None = None,
    ylabel: str | None = None,
) -> Path:
    """Several runs' ``y`` against ``x`` on one axis, one legend entry per run.

    Args:
        histories: run label -> history (mapping of 1-D arrays holding ``x`` and ``y``).
        path: the PNG to write.
        x, y: history keys. Known keys get their label and unit (``elongation`` drawn in %,
            ``force`` lbf, ``center_half_angle`` deg, ``displacement`` in, ``time`` s,
            ``step``, ``newton_iterations``); others are drawn as stored.
        title: axes title; ``xlabel``, ``ylabel`` override the axis labels.
    """
    fig = _figure((6.4, 4.4))
    ax = fig.add_subplot()
    for k, (name, history) in enumerate(histories.items()):
        xs, ys = _xy(history, x, y, f"histories[{name!r}]")
        colour = "#222222" if k == 0 else _LINE_COLOURS[(k - 1) % len(_LINE_COLOURS)]
        ax.plot(xs, ys, color=colour, lw=1.4, label=name, **_markers(len(xs)))
    ax.set_xlabel(xlabel if xlabel is not None else _QUANTITIES.get(x, (x, 1.0))[0])
    ax.set_ylabel(ylabel if ylabel is not None else _QUANTITIES.get(y, (y, 1.0))[0])
    if not histories:
        ax.text(0.5, 0.5, "no runs", transform=ax.transAxes, ha="center", va="center")
    _finish_axes(ax, title, legend=bool(histories))
    return _save(fig, path)
