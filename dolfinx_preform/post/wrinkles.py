"""Wrinkles measured across the drape's flank: crest spacing and amplitude along a line.

The drape's wrinkling indicator (:meth:`~..cases.drape.Drape.wrinkling_field`) says where
the blank's normal turns from shell to shell; this says how long and how high the waves
are. Along the row of shells whose reference centres lie nearest the line Y = ``y``
(in), between X = ``x_range``, the shells' current centre heights z(X) are detrended by a
least-squares polynomial of degree ``degree`` in X (the rounded pyramid's own shape) and
what is left is read as waves:

* crests: the interior local maxima of the residual above zero (above rounding);
* spacing: the mean distance between neighbouring crests (in), None below two crests;
* amplitude: half the residual's peak-to-peak (in); rms: its standard deviation (in).

A sine of amplitude a and wavelength λ ≫ h on a smooth trend gives back a and λ to the
grid's resolution (tested). ``DIR/levels.npz`` of a drape run holds the cell corners at
each output level (:func:`write_levels`, :func:`read_levels`), so the profile of a
finished run is one call (``benchmarks/wrinkle_profile.py``). Units: in.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = [
    "LEVELS_FILE",
    "crest_profile",
    "frames_so_far",
    "read_levels",
    "read_levels_so_far",
    "write_levels",
]

LEVELS_FILE = "levels.npz"


def crest_profile(X, x, y: float, x_range=(1.0, 7.0), degree: int = 4) -> dict:
    """Crests along Y ≈ ``y`` of the shells with reference corners X and current corners
    x (both (nc, 4, 3), in). Returns ``{"y", "shells", "crests", "spacing", "amplitude",
    "rms"}`` (in; ``y`` the row's actual reference Y)."""
    X = np.asarray(X, float)
    x = np.asarray(x, float)
    if X.shape != x.shape or X.ndim != 3 or X.shape[1:] != (4, 3):
        raise ValueError(f"corners must be two (nc, 4, 3) arrays, got {X.shape}, {x.shape}")
    lo, hi = x_range
    if not lo < hi:
        raise ValueError(f"x_range = {x_range!r}: must be (low, high) with low < high")
    C, c = X.mean(axis=1), x.mean(axis=1)
    rows = np.unique(np.round(C[:, 1], 9))
    y0 = float(rows[np.argmin(np.abs(rows - y))])
    sel = np.flatnonzero((np.abs(C[:, 1] - y0) < 1e-9) & (C[:, 0] > lo) & (C[:, 0] < hi))
    sel = sel[np.argsort(C[sel, 0])]
    if len(sel) < degree + 3:
        raise ValueError(
            f"only {len(sel)} shells along Y = {y0:g} in between X = {lo:g} and {hi:g} in: "
            f"need at least {degree + 3}"
        )
    xs, zs = C[sel, 0], c[sel, 2]
    r = zs - np.polyval(np.polyfit(xs, zs, degree), xs)
    floor = 1e-9 * np.abs(zs).max()  # rounding, not a wave
    crest = [
        i for i in range(1, len(r) - 1) if r[i] > r[i - 1] and r[i] >= r[i + 1] and r[i] > floor
    ]
    peaks = xs[crest]
    return {
        "y": y0,
        "shells": len(sel),
        "crests": [float(p) for p in peaks],
        "spacing": float(np.diff(peaks).mean()) if len(peaks) > 1 else None,
        "amplitude": float((r.max() - r.min()) / 2),
        "rms": float(r.std()),
    }


def write_levels(path: str | os.PathLike, frames: list[dict]) -> None:
    """``levels.npz``: the drape's cell corners at its output levels (rank 0 only).

    Arrays: ``penetration`` (n,) in; ``X``, ``x`` (n, nc, 4, 3) reference and current
    cyclic corners, in; ``shear`` (n, nc) deg; ``wrinkling`` (n, nc) deg, NaN off the
    free blank (and for levels restored from checkpoints that predate it). Written
    atomically (:func:`~..results.write_atomic`, mode 0644 like the other results);
    nothing when there are no frames."""
    frames = [f for f in frames if "X" in f]
    if not frames:
        return
    nc = len(frames[0]["values"])
    arrays = {
        "penetration": np.array([f["penetration"] for f in frames], float),
        "X": np.stack([f["X"] for f in frames]),
        "x": np.stack([f["x"] for f in frames]),
        "shear": np.stack([f["values"] for f in frames]),
        "wrinkling": np.stack([f.get("wrinkling", np.full(nc, np.nan)) for f in frames]),
    }
    from ..results import write_atomic

    write_atomic(path, lambda fh: np.savez_compressed(fh, **arrays))


def read_levels(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """The arrays of ``DIR/levels.npz`` (see :func:`write_levels`)."""
    path = Path(run_dir) / LEVELS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no output levels (a drape run writes them at its end)")
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def frames_so_far(run_dir: str | os.PathLike) -> tuple[list[dict], str]:
    """(frames, source): a drape run's output levels as picture frames (``penetration``,
    ``X``, ``x``, ``values`` the shear, ``wrinkling``), from ``DIR/levels.npz`` or, for a
    run that has none yet (running or killed), from the frames of its newest complete
    checkpoint (:func:`~..checkpoint.newest_checkpoint`; they may carry
    ``shear_profiles`` too). ``source`` names the file read; ([], "") when there is
    neither."""
    import pickle

    from ..checkpoint import newest_checkpoint

    run_dir = Path(run_dir)
    if (run_dir / LEVELS_FILE).is_file():
        z = read_levels(run_dir)
        keys = {"X": "X", "x": "x", "values": "shear", "wrinkling": "wrinkling"}
        frames = [
            {"penetration": float(p), **{k: z[src][i] for k, src in keys.items()}}
            for i, p in enumerate(z["penetration"])
        ]
        return frames, LEVELS_FILE
    ck = newest_checkpoint(run_dir)
    if ck is None or not (ck / "frames.pkl").is_file():
        return [], ""
    with open(ck / "frames.pkl", "rb") as f:
        frames = [fr for fr in pickle.load(f) if "X" in fr]
    return frames, f"{ck.name}/frames.pkl"


def read_levels_so_far(run_dir: str | os.PathLike) -> tuple[dict, str]:
    """(levels, source): the arrays of ``DIR/levels.npz`` (:func:`read_levels`) or, for a
    run that has none yet (running, stopped, killed), the output levels so far from the
    picture frames of its newest complete checkpoint (:func:`frames_so_far`), with the
    same keys ("X", "x", "wrinkling" as lists of per-level arrays). ``source`` names the
    file read."""
    run_dir = Path(run_dir)
    if (run_dir / LEVELS_FILE).is_file():
        return read_levels(run_dir), LEVELS_FILE
    frames, source = frames_so_far(run_dir)
    if not source:
        raise FileNotFoundError(f"{run_dir}: neither {LEVELS_FILE} nor a checkpoint")
    nc = len(frames[0]["values"]) if frames else 0
    return {
        "penetration": np.array([fr["penetration"] for fr in frames], float),
        "X": [fr["X"] for fr in frames],
        "x": [fr["x"] for fr in frames],
        "wrinkling": [fr.get("wrinkling", np.full(nc, np.nan)) for fr in frames],
    }, source
