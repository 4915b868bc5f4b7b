"""Re-draw the pictures of a finished or stopped run from its files.

Reads ``history.csv`` (the converged steps), ``case.toml`` (the geometry and the jamming
thresholds), ``summary.json`` (the status; a killed run has none) and, when present,
``final_state.npz`` (the last converged state), and writes ``force.png``,
``center_angle.png`` and ``deformed_final.png``. A drape run gets ``curves.png`` and,
from its output levels (``levels.npz``, or a killed run's newest complete checkpoint)
and ``shear_profile.csv``, ``drape.png``, ``shear_map.png``, ``wrinkling_map.png`` and
``shear_profile.png`` (the same files as the run's). A study directory (``study.toml``)
gets its ``study.png`` again. Units: inch, lbf, degrees; elongations drawn in %.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..exceptions import InputError
from .plots import Pictures  # the re-plots' result

__all__ = ["Pictures", "replot", "replot_bias_extension", "replot_drape"]


def replot(directory: str | os.PathLike, out: str | os.PathLike | None = None) -> Pictures:
    """Re-draw the plots of the run (or study) in ``directory`` into ``out`` (default: the
    same directory); return the files written (:class:`Pictures`, with a note for each
    picture the run's files no longer allow). Bad directories raise InputError
    ``run_dir``."""
    d = Path(directory)
    if not d.is_dir():
        raise InputError("run_dir", f"{d} is not a directory: must be a run or study directory")
    target = Path(out) if out is not None else d
    if (d / "study.toml").is_file():
        return Pictures([_replot_study(d, target)])
    if not (d / "history.csv").is_file():
        raise InputError(
            "run_dir", f"{d} has no history.csv or study.toml: must be a run or study directory"
        )
    if not (d / "case.toml").is_file():
        raise InputError("run_dir", f"{d} has no case.toml: must be a run directory")
    from ..cases.registry import case_entry
    from ..config import read_toml

    name = read_toml(d / "case.toml").get("case")
    draw = case_entry(str(name)).replot_function()
    if draw is None:
        raise InputError("run_dir", f"{d}: the case {name!r} has no pictures to re-draw")
    drawn = draw(d, target)
    return drawn if isinstance(drawn, Pictures) else Pictures(drawn)


def replot_bias_extension(d: Path, target: Path) -> Pictures:
    """Force, centre angle (with the pin-jointed theory and the jamming thresholds) and
    the final deformed shape of a bias-extension run directory ``d``, into ``target``."""
    from ..api import Run
    from .plots import plot_center_angle, plot_deformed, plot_force_elongation

    run = Run(d)
    h = run.history
    if not len(h.get("elongation", ())):
        raise InputError("run_dir", f"{d}: history.csv has no converged step: nothing to plot")
    case = run.case
    status = run.status
    if (d / "summary.json").is_file():
        status = json.loads((d / "summary.json").read_text()).get("status", status)
    m = case.mesh
    title = f"{case.case} {m.length:g} × {m.width:g} in, cell {m.cell:.4g} in: {status}"
    target.mkdir(parents=True, exist_ok=True)
    written = [plot_force_elongation(h, target / "force.png", title=title)]
    jam = case.medium_parameters().jamming_half_angles(m.fiber_angle)
    written.append(
        plot_center_angle(
            h,
            target / "center_angle.png",
            length=m.length,
            width=m.width,
            initial_half_angle=m.fiber_angle,
            title=title,
            jamming_half_angles=jam,
        )
    )
    try:
        state = run.final_state
    except InputError:
        why = "no final_state.npz (a run killed before its end)"
        return Pictures(written, [f"deformed_final.png not drawn: {why}"])
    written.append(
        plot_deformed(
            state["nodes"] + state["displacement"],
            state["quads"],
            state["half_fiber_angle"],
            target / "deformed_final.png",
            tows=state["tows"],
            tow_family=state["tow_family"],
            label="half fiber angle (deg)",
            title=f"{title}, at {100 * float(state['elongation']):.3g} %",
            undeformed_xy=state["nodes"],
        )
    )
    return Pictures(written)


def _replot_study(d: Path, target: Path) -> Path:
    from ..cases.registry import case_entry
    from ..study import MEMBERS_FILE, PLOT_FILE, Study

    study = Study.from_toml(d / "study.toml")
    plot_study_comparison = case_entry(study.definition.case).study_plot_function()
    if plot_study_comparison is None:
        raise InputError("run_dir", f"{d}: the case {study.definition.case!r} has no study plot")
    members_file = d / MEMBERS_FILE
    if not members_file.is_file():
        raise InputError("run_dir", f"{d} has no {MEMBERS_FILE}: no member finished yet")
    members = json.loads(members_file.read_text())["members"]
    for m in members:  # the study may have been moved: members live under d
        m["run_dir"] = os.fspath(d / "members" / m["id"])
    members = [m for m in members if (Path(m["run_dir"]) / "history.csv").is_file()]
    target.mkdir(parents=True, exist_ok=True)
    return plot_study_comparison({m["id"]: m for m in members}, study, target / PLOT_FILE)


def replot_drape(d: Path, target: Path) -> Pictures:
    """The pictures of a drape run directory ``d`` into ``target``
    (:func:`~.drape_plots.draw_drape_pictures`): the curves from ``history.csv``; the
    output levels from ``levels.npz`` (written at the run's end, also when it stopped
    or failed) or, for a run killed before it, the newest complete checkpoint's frames
    (:func:`~.wrinkles.frames_so_far`); their shear profiles from
    ``shear_profile.csv`` where it exists. A run with no level in either (it reached
    none, or was killed before its first checkpoint) gets ``curves.png`` and a note. A
    file that cannot be read is an InputError ``run_dir`` naming it."""
    import pickle
    import zipfile

    from ..api import Run
    from .drape_plots import drape_title, draw_drape_pictures
    from .shear_profile import PROFILE_FILE
    from .wrinkles import frames_so_far

    run = Run(d)
    h = run.history
    if not len(h.get("penetration", ())):
        raise InputError("run_dir", f"{d}: history.csv has no converged step: nothing to plot")
    case = run.case
    bad = (OSError, ValueError, KeyError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile)
    try:
        frames, _source = frames_so_far(d)
    except bad as e:
        raise InputError("run_dir", f"{d}: its output levels cannot be read ({e})") from None
    if (d / PROFILE_FILE).is_file():
        profiles = run.shear_profiles  # keyed by the levels' penetrations, written by repr
        for f in frames:
            if f["penetration"] in profiles:
                f["shear_profiles"] = profiles[f["penetration"]]
    target.mkdir(parents=True, exist_ok=True)
    title = drape_title(case, run.status)
    # levels.npz is written only with a level in it
    no_levels = (
        "no output level in levels.npz or a complete checkpoint (the run reached none, or "
        "was killed before its first checkpoint)"
    )
    return draw_drape_pictures(h, frames, case.tools.punch_radius, target, title, no_levels)
