"""Comparison pictures: a study's members side by side, a calibration's fit.

Matplotlib figures drawn without pyplot and written atomically (as
:mod:`dolfinx_preform.post.plots`). Units: elongation drawn in %, force in lbf, angles
in degrees.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .plots import _LINE_COLOURS, THESIS_JAMMING_BAND, _figure, _finish_axes, _markers, _save
from .theory import pin_jointed_half_angle, pin_jointed_lock_elongation

__all__ = ["plot_calibration", "plot_study_comparison"]


def _label(member: Mapping) -> str:
    settings = member.get("settings", {})
    text = ", ".join(
        f"{k.split('.')[-1]} = {v:g}" if isinstance(v, float) else f"{k.split('.')[-1]} = {v}"
        for k, v in settings.items()
    )
    status = member.get("status", "")
    tail = "" if status == "completed" else f" ({status})"
    return f"{member.get('id', '')}: {text}{tail}"


def plot_study_comparison(members: Mapping[str, Mapping], study, path: str | os.PathLike) -> Path:
    """Force and centre half fiber angle against elongation, one curve per member.

    ``members``: id -> record with ``run_dir``, ``settings``, ``status``; ``study`` the
    :class:`~dolfinx_preform.study.Study` (its cases give the geometries whose
    pin-jointed theory is drawn dashed on the angle panel, with the thesis' 15–20° final
    jamming band shaded, and the medium's stage-2 and stage-3 thresholds as half angles,
    dotted: grey when all members share them, else in each member's colour).
    """
    from ..results import read_history

    fig = _figure((11.0, 4.6))
    ax_f, ax_a = fig.subplots(1, 2)
    geometries = []
    for case in study.cases:
        g = (case.mesh.length, case.mesh.width, case.mesh.fiber_angle)
        if g not in geometries:
            geometries.append(g)
    ax_a.axhspan(
        *THESIS_JAMMING_BAND,
        color="#f4d03f",
        alpha=0.22,
        lw=0,
        label="thesis: final jamming, 15–20°",
    )
    for k, (L, W, t0) in enumerate(geometries):
        lock = pin_jointed_lock_elongation(L, W, t0)
        e = np.linspace(0.0, lock, 300)
        th = pin_jointed_half_angle(e, L, W, t0)
        name = (
            "pin-jointed theory" if len(geometries) == 1 else f"pin-jointed {L:g}×{W:g}, ±{t0:g}°"
        )
        ax_a.plot(
            100 * e, th, ls="--", lw=1.2, color="#2e6fb7" if k == 0 else "#7fa7d9", label=name
        )
    case_of = {m.id: c for m, c in zip(study.members, study.cases, strict=True)}
    thresholds = {
        mid: case_of[mid].medium_parameters().jamming_half_angles(case_of[mid].mesh.fiber_angle)
        for mid in members
        if mid in case_of
    }
    shared = len(set(thresholds.values())) <= 1
    top = 0.0
    for k, (mid, m) in enumerate(members.items()):
        h = read_history(Path(m["run_dir"]) / "history.csv")
        if not len(h.get("elongation", ())):
            continue
        colour = "#222222" if k == 0 else _LINE_COLOURS[(k - 1) % len(_LINE_COLOURS)]
        e = 100 * h["elongation"]
        top = max(top, float(e.max()))
        kw = {"color": colour, "lw": 1.4, **_markers(len(e))}
        ax_f.plot(e, h["force"], label=_label(m), **kw)
        ax_a.plot(e, h["center_half_angle"], **kw)
        if mid in thresholds and (not shared or k == 0):
            # the medium's stage thresholds as half angles: where jamming sets in
            for a in thresholds[mid]:
                ax_a.axhline(a, color="#7f8c8d" if shared else colour, ls=":", lw=1.0, zorder=1)
    for ax in (ax_f, ax_a):
        ax.set_xlabel("elongation (%)")
        ax.set_xlim(0.0, 1.05 * top if top > 0 else None)
    ax_f.set_ylabel("axial force (lbf)")
    ax_a.set_ylabel("centre half fiber angle (deg)")
    ax_a.set_ylim(bottom=0.0)
    _finish_axes(ax_f, "force", legend=bool(members))
    _finish_axes(ax_a, "centre fiber angle", legend=True)
    keys = ", ".join(study.keys)
    fig.suptitle(f"{study.definition.case} study over {keys} ({len(study.members)} members)")
    return _save(fig, path)


def plot_calibration(
    measured: tuple[np.ndarray, np.ndarray],
    fitted: tuple[np.ndarray, np.ndarray],
    path: str | os.PathLike,
    *,
    start: tuple[np.ndarray, np.ndarray] | None = None,
    title: str = "",
    parameters: Sequence[str] = (),
) -> Path:
    """Measured force–elongation points against the fitted model (and the start), with the
    residuals (lbf) below. Each curve is (elongation as a fraction, force in lbf)."""
    e_m, f_m = (np.asarray(a, float) for a in measured)
    e_f, f_f = (np.asarray(a, float) for a in fitted)
    fig = _figure((6.4, 5.8))
    ax, ax_r = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    ax.plot(100 * e_m, f_m, "o", color="#c0392b", ms=4, label="measured", zorder=4)
    ax.plot(100 * e_f, f_f, color="#222222", lw=1.6, label="fitted model", zorder=3)
    if start is not None:
        ax.plot(
            100 * start[0],
            start[1],
            color="#7f8c8d",
            lw=1.2,
            ls="--",
            label="model at the start values",
        )
    ax.set_ylabel("axial force (lbf)")
    _finish_axes(ax, title, legend=True)
    if parameters:
        ax.text(
            0.02,
            0.97,
            "\n".join(parameters),
            transform=ax.transAxes,
            va="top",
            fontsize=8,
            family="monospace",
        )
    f_at = np.interp(e_m, e_f, f_f) if len(e_f) else np.full_like(f_m, np.nan)
    ax_r.axhline(0.0, color="#999999", lw=0.8)
    ax_r.plot(100 * e_m, f_at - f_m, "o-", color="#c0392b", ms=3, lw=0.8)
    ax_r.set_xlabel("elongation (%)")
    ax_r.set_ylabel("fit − measured (lbf)")
    ax_r.set_xlim(left=0.0)
    _finish_axes(ax_r, "", legend=False)
    return _save(fig, path)
