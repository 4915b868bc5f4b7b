"""The drape's shear angle on the punch along two lines through the pole, against the
pin-jointed net on a sphere of the punch's radius (issue 4's report).

The two lines of the undeformed ±45° blank, through the pole:

* ``axis``: the blank's x axis (y = W/2). It bisects the tows, so it is the pin-jointed
  net's most sheared line (crossings i = −j of
  :func:`~.theory.pin_jointed_net_on_sphere`);
* ``diagonal``: the 45° line through the pole along the tow through it, one of the net's
  two generators (crossings j = 0 or i = 0), where the net does not shear at all: on a
  square blank its diagonal x − L/2 = y − W/2; where the tow through the pole runs the
  other way (a blank whose pole node carries the other colour, nx/2 + ny/2 odd) the line
  x − L/2 = −(y − W/2). A blank with no crossing on either line has no diagonal profile.

And ``all``: every crossing on the punch, wherever it is, for the whole contact patch.

The run's value is the shear angle (|90° − the angle between the tows|) of each tow
crossing whose shell lies on the line (centroid within 0.51 of a cell width of it, in the
undeformed blank) and touches the punch at all four nodes (gap below 1e-3 of a cell
width), against its undeformed distance r from the pole. The net's value is taken at the
crossing's own undeformed position (the shells next to the pole lie on both lines), by
bilinear interpolation between the net's crossings, which sit at
spacing · (i e₊ + j e₋) in the undeformed plane, spacing = radius / ``NET_DIVISIONS``
(0.05 in on the thesis punch, against the tows' 0.236 in): a net much finer than the
tows, so the reference is the continuous fishnet's, not one tied to the mesh (its shear
depends on r / radius only, so its cost does not grow with the punch).

Only for tows that cross at 90° (``mesh.fiber_angle`` = 45°), as the net does; other
blanks get no profile. Units: in, degrees.
"""

from __future__ import annotations

import csv
import functools
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..results import write_bytes_atomic
from .theory import pin_jointed_net_on_sphere

__all__ = [
    "LINES",
    "NET_DIVISIONS",
    "PROFILE_COLUMNS",
    "PROFILE_FILE",
    "line_direction",
    "line_offset",
    "net_shear",
    "plot_profiles",
    "profile_summary",
    "read_profiles",
    "write_profiles",
]

#: The two lines through the pole (see the module's docstring), and ``"all"``: every
#: crossing on the punch.
LINES = ("axis", "diagonal", "all")
#: The reference net's crossings are radius / NET_DIVISIONS apart (0.05 in on the thesis
#: punch).
NET_DIVISIONS = 40
#: ``DIR/shear_profile.csv``: one row per crossing on a line at each output level.
PROFILE_FILE = "shear_profile.csv"
PROFILE_COLUMNS = ["penetration", "line", "x", "y", "r", "shear", "pin_jointed"]


def line_direction(line: str, diagonal_sign: int = 1) -> tuple[float, float] | None:
    """The unit direction of ``line`` in the blank's plane: (1, 0) for ``"axis"``,
    (±1, 1)/√2 for ``"diagonal"`` (the sign of the tow through the pole), None for
    ``"all"``."""
    if line not in LINES:
        raise ValueError(f"line = {line!r}: must be one of {LINES}")
    if line == "all":
        return None
    if line == "axis":
        return (1.0, 0.0)
    return (math.copysign(math.sqrt(0.5), diagonal_sign), math.sqrt(0.5))


def line_offset(xy, direction) -> np.ndarray:
    """Distance (in) of the points ``xy`` ((m, 2), from the pole) from the line through
    the pole along the unit ``direction``."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    return np.abs(xy[:, 0] * direction[1] - xy[:, 1] * direction[0])


@functools.lru_cache(maxsize=4)
def _net_field(radius: float):
    """The pin-jointed net's shear (deg) on a sphere of ``radius`` (in) as an interpolant
    over the net's crossing indices (i, j): bilinear, NaN where a corner is undefined or
    outside the net. Returns (interpolant, spacing). About 0.6 s the first time."""
    from scipy.interpolate import RegularGridInterpolator

    a = radius / NET_DIVISIONS
    n = math.ceil(0.5 * math.pi * NET_DIVISIONS) + 1  # to the equator along a generator
    ij, _P, shear = pin_jointed_net_on_sphere(radius, a, n)
    grid = np.full((2 * n + 1, 2 * n + 1), np.nan)
    grid[ij[:, 0] + n, ij[:, 1] + n] = shear
    k = np.arange(-n, n + 1, dtype=float)
    return RegularGridInterpolator((k, k), grid, bounds_error=False, fill_value=np.nan), a


def net_shear(radius: float, xy) -> np.ndarray:
    """The pin-jointed net's shear angle (deg) at undeformed in-plane positions ``xy``
    ((m, 2), in, from the pole, x along the blank's x axis) of a ±45° blank draped on a
    sphere of ``radius`` (in): crossing (i, j) of
    :func:`~.theory.pin_jointed_net_on_sphere` sits at spacing · (i e₊ + j e₋),
    e± = (±1, 1)/√2, and the net's shear is interpolated bilinearly between its
    crossings; NaN past the net."""
    f, a = _net_field(float(radius))
    xy = np.asarray(xy, float).reshape(-1, 2)
    i = (xy[:, 0] + xy[:, 1]) / (math.sqrt(2.0) * a)
    j = (xy[:, 1] - xy[:, 0]) / (math.sqrt(2.0) * a)
    return f(np.stack([i, j], axis=1))


def write_profiles(path: Path, frames: Sequence[Mapping]) -> Path | None:
    """``shear_profile.csv`` from the frames' ``shear_profiles`` (rank 0 only): columns
    :data:`PROFILE_COLUMNS` (penetration, the line, the crossing's undeformed x and y
    from the pole and its distance r, in; the run's and the net's shear, deg). Written
    whole or not at all (:func:`~..results.write_bytes_atomic`); None (and nothing
    written) when no frame has a profile."""
    if not any(f.get("shear_profiles") for f in frames):
        return None
    keys = PROFILE_COLUMNS[2:]
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(PROFILE_COLUMNS)
    for f in frames:
        for line, prof in (f.get("shear_profiles") or {}).items():
            for values in zip(*(prof[k] for k in keys), strict=True):
                w.writerow([repr(float(f["penetration"])), line, *map(repr, map(float, values))])
    write_bytes_atomic(path, buf.getvalue().encode("utf-8"))
    return Path(path)


def read_profiles(path: Path) -> dict[float, dict[str, dict[str, np.ndarray]]]:
    """``shear_profile.csv`` read back: penetration (in) -> line -> the arrays ``x``,
    ``y``, ``r``, ``shear``, ``pin_jointed`` (as :meth:`~..cases.drape.Drape.shear_profiles`
    gives them, without ``direction``), in the file's order. Every level the file names
    has every set of :data:`LINES` (empty where it has no row: the file holds crossings
    only)."""
    keys = PROFILE_COLUMNS[2:]
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows or rows[0] != PROFILE_COLUMNS:
        raise ValueError(f"{path}: not a shear profile file (its header must be {PROFILE_COLUMNS})")
    out: dict[float, dict[str, dict[str, list]]] = {}
    for row in rows[1:]:
        if row[1] not in LINES:
            raise ValueError(f"{path}: line {row[1]!r}: must be one of {LINES}")
        level = out.setdefault(float(row[0]), {ln: {k: [] for k in keys} for ln in LINES})
        prof = level[row[1]]
        for k, v in zip(keys, row[2:], strict=True):
            prof[k].append(float(v))
    return {
        d: {ln: {k: np.array(v, float) for k, v in prof.items()} for ln, prof in lines.items()}
        for d, lines in out.items()
    }


def profile_summary(frames: Sequence[Mapping]) -> list[dict]:
    """Per output level and line: the crossings on the punch (``crossings``), the
    largest r among them (``contact_radius``, in), the run's and the net's largest shear
    there (deg), and the root-mean-square and largest difference, run − net (deg). A
    line with no crossing on the punch has ``crossings`` 0 and the rest None."""
    out = []
    for f in frames:
        profiles = f.get("shear_profiles")
        if not profiles:
            continue
        level: dict = {"penetration": float(f["penetration"])}
        for line, prof in profiles.items():
            r, s, p = (np.asarray(prof[k], float) for k in ("r", "shear", "pin_jointed"))
            ok = np.isfinite(p)
            d = s[ok] - p[ok]
            level[line] = {
                "crossings": len(r),
                "contact_radius": float(r.max()) if len(r) else None,
                "max_shear": float(s.max()) if len(s) else None,
                "max_pin_jointed": float(p[ok].max()) if ok.any() else None,
                "rms_difference": float(np.sqrt(np.mean(d * d))) if len(d) else None,
                "max_difference": float(d[np.argmax(np.abs(d))]) if len(d) else None,
            }
        out.append(level)
    return out


def plot_profiles(frames: Sequence[Mapping], radius: float, path: Path, title: str = ""):
    """``shear_profile.png``: one panel per line (and one for every crossing on the
    punch) against r, the run's crossings at each output level (filled markers), the
    pin-jointed net at each of them (open markers, the values compared) and along the
    line itself (dashed; the crossings lie up to half a cell off it). Levels without a
    crossing on the punch are left out; None (and nothing drawn) when no level has one."""
    frames = [
        f for f in frames if any(len(p["r"]) for p in (f.get("shear_profiles") or {}).values())
    ]
    if not frames:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .drape_plots import _save

    lines = [ln for ln in LINES if any(ln in f["shear_profiles"] for f in frames)]
    empty = {k: np.array([]) for k in ("r", "shear", "pin_jointed")}
    fig, axes = plt.subplots(1, len(lines), figsize=(5.5 * len(lines), 4.2), sharey=True)
    axes = np.atleast_1d(axes)
    r_max = max(
        (max(p["r"], default=0.0) for f in frames for p in f["shear_profiles"].values()),
        default=0.0,
    )
    r_max = max(r_max, 0.25) * 1.1
    titles = {
        "axis": "along the blank's x axis (between the tows)",
        "diagonal": "along the blank's diagonal (along a tow)",
        "all": "every crossing",
    }
    for ax, line in zip(axes, lines, strict=True):
        direction = next(
            (
                f["shear_profiles"][line].get("direction")
                for f in frames
                if line in f["shear_profiles"]
            ),
            None,
        )
        if line != "all":
            direction = direction or line_direction(line)
            rn = np.linspace(0.0, r_max, 200)
            net = net_shear(radius, np.outer(rn, direction))
            ax.plot(rn, net, "k--", lw=1, label="pin-jointed net on the line")
        for k, f in enumerate(frames):
            prof, colour = f["shear_profiles"].get(line, empty), f"C{k % 10}"
            label = f"{f['penetration']:g} in"
            ax.plot(prof["r"], prof["shear"], "o", ms=4, color=colour, label=label)
            ax.plot(prof["r"], prof["pin_jointed"], "o", ms=7, mfc="none", color=colour)
        ax.set_title(f"on the punch, {titles[line]}", fontsize=9)
        ax.set_xlabel("undeformed distance from the pole (in)")
        ax.grid(alpha=0.3)
    axes[0].plot([], [], "o", ms=7, mfc="none", color="grey", label="the net at each crossing")
    axes[0].set_ylabel("shear angle (deg)")
    axes[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)
