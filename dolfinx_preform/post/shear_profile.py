"""The drape's shear angle on the punch along two lines through the pole, against the
pin-jointed net on a sphere of the punch's radius (issue 4's report).

The two lines of the undeformed ±45° blank, through the pole:

* ``axis``: the blank's x axis (y = W/2). It bisects the tows, so it is the pin-jointed
  net's most sheared line (crossings i = −j of
  :func:`~.theory.pin_jointed_net_on_sphere`);
* ``diagonal``: the blank's diagonal x − L/2 = y − W/2, along the tow through the pole,
  one of the net's two generators (crossings j = 0), where the net does not shear at
  all.

The run's value is the shear angle (|90° − the angle between the tows|) of each tow
crossing whose shell lies on the line (centroid within 0.51 of a cell width of it, in the
undeformed blank) and touches the punch at all four nodes (gap below 1e-3 of a cell
width), against its undeformed distance r from the pole. The net's value is taken at the
crossing's own undeformed position (the shells next to the pole lie on both lines), by
bilinear interpolation between the net's crossings, which sit at
``NET_SPACING`` · (i e₊ + j e₋) in the undeformed plane: a net much finer than the tows,
so the reference is the continuous fishnet's, not one tied to the mesh.

Only for tows that cross at 90° (``mesh.fiber_angle`` = 45°), as the net does; other
blanks get no profile. Units: in, degrees.
"""

from __future__ import annotations

import csv
import functools
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .theory import pin_jointed_net_on_sphere

__all__ = [
    "LINES",
    "NET_SPACING",
    "PROFILE_COLUMNS",
    "PROFILE_FILE",
    "net_shear",
    "plot_profiles",
    "profile_summary",
    "write_profiles",
]

#: The two lines through the pole (see the module's docstring).
LINES = ("axis", "diagonal")
#: Spacing of the reference net's crossings, in (a fortieth of the punch radius at the
#: most: the thesis punch's net has 0.05 in, against the tows' 0.236 in).
NET_SPACING = 0.05
#: ``DIR/shear_profile.csv``: one row per crossing on a line at each output level.
PROFILE_FILE = "shear_profile.csv"
PROFILE_COLUMNS = ["penetration", "line", "x", "y", "r", "shear", "pin_jointed"]


@functools.lru_cache(maxsize=4)
def _net_field(radius: float):
    """The pin-jointed net's shear (deg) on a sphere of ``radius`` (in) as an interpolant
    over the net's crossing indices (i, j): bilinear, NaN where a corner is undefined or
    outside the net. Returns (interpolant, spacing)."""
    from scipy.interpolate import RegularGridInterpolator

    a = min(NET_SPACING, radius / 40.0)
    n = math.ceil(0.5 * math.pi * radius / a) + 1  # to the equator along a generator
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
    through a temporary file; None (and nothing written) when no frame has a profile."""
    if not any(f.get("shear_profiles") for f in frames):
        return None
    keys = PROFILE_COLUMNS[2:]
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(PROFILE_COLUMNS)
        for f in frames:
            for line, prof in (f.get("shear_profiles") or {}).items():
                for values in zip(*(prof[k] for k in keys), strict=True):
                    w.writerow(
                        [repr(float(f["penetration"])), line, *map(repr, map(float, values))]
                    )
    os.replace(tmp, path)
    return path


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
    """``shear_profile.png``: one panel per line, the run's crossings at each output
    level (markers) and the pin-jointed net (line) against r; None when no frame has a
    profile."""
    frames = [f for f in frames if f.get("shear_profiles")]
    if not frames:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .drape_plots import _save

    fig, axes = plt.subplots(1, len(LINES), figsize=(11, 4.2), sharey=True)
    r_max = max(
        (max(f["shear_profiles"][ln]["r"], default=0.0) for f in frames for ln in LINES),
        default=0.0,
    )
    r_max = max(r_max, 0.25) * 1.1
    for ax, line in zip(axes, LINES, strict=True):
        rn = np.linspace(0.0, r_max, 200)
        unit = (1.0, 0.0) if line == "axis" else (math.sqrt(0.5), math.sqrt(0.5))
        ax.plot(rn, net_shear(radius, np.outer(rn, unit)), "k--", lw=1, label="pin-jointed net")
        for k, f in enumerate(frames):
            prof = f["shear_profiles"][line]
            label = f"{f['penetration']:g} in"
            ax.plot(prof["r"], prof["shear"], "o", ms=3.5, color=f"C{k % 10}", label=label)
        what = "x axis (between the tows)" if line == "axis" else "diagonal (along a tow)"
        ax.set_title(f"on the punch, along the blank's {what}", fontsize=9)
        ax.set_xlabel("undeformed distance from the pole (in)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("shear angle (deg)")
    axes[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)
