"""Run the drape case into a run directory (as :func:`.runner.run_case` for the bias case).

``DIR/history.csv``  one row per converged step (:data:`.drape.HISTORY_COLUMNS`), fsync'ed;
``DIR/summary.json`` status, reason, final state, energy shares, largest penetration
                     against the tow thickness, timings, units, the case;
``DIR/case.toml``    the resolved case;
``DIR/fields/``      displacement, fiber angle and shear angle per output step (VTX/XDMF);
``DIR/drape.png``    oblique and top renders at the output levels, coloured by shear angle;
``DIR/shear_map.png`` shear angle over the undeformed blank at the last output level;
``DIR/wrinkling_map.png`` the wrinkling field (:meth:`.drape.Drape.wrinkling_field`) there;
``DIR/curves.png``   punch force, draw-in and energies against the punch travel;
``DIR/levels.npz``   the blank's cell corners, shear and wrinkling at each output level
                     (:func:`~..post.wrinkles.write_levels`; also for a run that stopped);
``DIR/shear_profile.csv`` the shear on the punch along the blank's x axis and diagonal,
                     and at every crossing on it, at each output level, against the
                     pin-jointed net on a sphere of the punch's radius
                     (:mod:`~..post.shear_profile`; ±45° blanks only; also for a run
                     that stopped), drawn in ``DIR/shear_profile.png``.

``preform plot DIR`` draws the pictures again from these files
(:func:`~..post.replot.replot_drape`).

Units: in, lbf, s, lbf·in, degrees.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from .. import __version__
from ..config import case_to_dict, case_to_toml
from ..post.shear_profile import PROFILE_FILE, profile_summary, write_profiles
from ..post.wrinkles import LEVELS_FILE, write_levels
from ..results import (
    HISTORY_FILE,
    SUMMARY_FILE,
    HistoryWriter,
    _on_rank0,
    discard_if_empty,
    prepare_run_directory,
    write_json_atomic,
)
from ..solver.lifetime import release_run
from .runner import UNITS

__all__ = ["add_frame", "drape_summary", "run_drape", "write_results"]


def _gather_cells(run, values, wrinkling=None):
    """Reference and current cyclic corners and one value per cell (and, if given, the
    wrinkling field per cell), on rank 0, with the shear profiles on the punch
    (:meth:`~.drape.Drape.shear_profiles`, ``"shear_profiles"``, None where the blank
    has none). Collective."""
    from ..post.measures import cell_node_positions

    profiles = run.shear_profiles()
    mesh = run.preform.membrane
    n = mesh.topology.index_map(2).size_local
    X, x = cell_node_positions(mesh, run.system.u)
    orig = mesh.topology.original_cell_index[:n]
    w = np.full(n, np.nan) if wrinkling is None else wrinkling[:n]
    parts = mesh.comm.gather((orig, X[:n], x[:n], values[:n], w), root=0)
    if mesh.comm.rank != 0:
        return None
    order = np.argsort(np.concatenate([p[0] for p in parts]))
    cyc = [0, 1, 3, 2]
    frame = {
        "X": np.concatenate([p[1] for p in parts])[order][:, cyc],
        "x": np.concatenate([p[2] for p in parts])[order][:, cyc],
        "values": np.concatenate([p[3] for p in parts])[order],
    }
    if wrinkling is not None:
        frame["wrinkling"] = np.concatenate([p[4] for p in parts])[order]
    frame["shear_profiles"] = profiles
    return frame


def add_frame(run, shear, penetration: float, frames: list) -> None:
    """The state at an output level (:func:`_gather_cells` of ``shear``, the shear angle
    per cell, with the wrinkling field and the shear profiles) appended to rank 0's
    ``frames``. Collective."""
    frame = _gather_cells(run, shear.x.array, run.wrinkling_field())
    if frame is not None:
        frame["penetration"] = penetration
        frames.append(frame)


def run_drape(case, out, comm=MPI.COMM_WORLD, *, restart: bool = False, on_step=None):
    """Run the drape ``case`` into ``out``; returns ``(outcome, run_dir)``."""
    import dolfinx.fem as fem

    from .drape import HISTORY_COLUMNS, Drape
    from .drape_restart import DrapeCheckpointer

    if case.solver.method == "explicit":  # central differences: cases/drape_explicit.py
        from .drape_explicit import run_drape_explicit

        return run_drape_explicit(case, out, comm, restart=restart, on_step=on_step)
    resume_from = None
    if restart:  # a checkpoint of the same case, or one line and nothing written
        from .restart import check_restart

        resume_from = check_restart(out, case, comm)
    run_dir = prepare_run_directory(out, comm, restart=restart)
    try:
        t_setup = time.perf_counter()
        run = Drape(case, comm)
        t_setup = time.perf_counter() - t_setup
    except BaseException:
        discard_if_empty(run_dir, run_dir.created, comm)
        raise
    resume = None
    fields_dir = Path(run_dir) / "fields"
    if resume_from is not None:
        from .drape_restart import restore_drape
        from .restart import reset_history

        resume = restore_drape(run, *resume_from)
        reset_history(run_dir, HISTORY_COLUMNS, resume.history, comm)
        fields_dir = fields_dir / f"restart-step{resume.step:06d}"
    shear = fem.Function(run.angle.function_space, name="shear_angle")
    frames: list[dict] = list(resume.frames) if resume is not None else []
    out_cfg = case.output
    writer = None
    if out_cfg.fields:
        from ..post.fields import FieldWriter

        writer = FieldWriter(
            comm, fields_dir, [run.system.u], [run.angle, shear], out_cfg.field_format
        )
    checkpointer = DrapeCheckpointer(
        run_dir, out_cfg.checkpoint_every, case_to_dict(case), comm, frames
    )
    with HistoryWriter(Path(run_dir) / HISTORY_FILE, HISTORY_COLUMNS, comm) as history:
        if comm.rank == 0:
            (Path(run_dir) / "case.toml").write_text(case_to_toml(case))

        def step_done(row, milestone, newton):
            history.append(row)
            due = milestone or row["step"] % out_cfg.every == 0
            if due or milestone:
                shear.x.array[:] = 90.0 - run.angle.x.array
                shear.x.scatter_forward()
            if due and writer is not None:
                writer.write(row["penetration"])
            if milestone:  # the pictures' and levels.npz's state at the output level
                add_frame(run, shear, row["penetration"], frames)
            if on_step is not None:
                on_step(row, milestone, newton)

        try:
            outcome = run.run(on_step=step_done, resume=resume, checkpoint=checkpointer)
        finally:
            if writer is not None:
                writer.close()
    summary = drape_summary(run, outcome, t_setup, frames)
    summary.update(
        newton_iterations=outcome.newton_iterations,
        time_in_newton=run.newton.solve_time,
        time_assembling_jacobian=run.system.timers["jacobian"],
        restarted_from_step=resume.step if resume is not None else None,
    )
    write_results(run, outcome, frames, run_dir, summary)
    release_run(run, comm=comm)
    return outcome, run_dir


def write_results(run, outcome, frames, run_dir, summary: dict) -> None:
    """What both drape solvers write at the end of a run: ``summary.json``,
    ``levels.npz``, ``shear_profile.csv`` and (``output.plots``) the pictures. Collective."""
    comm, run_dir = run.comm, Path(run_dir)
    write_json_atomic(run_dir / SUMMARY_FILE, summary, comm)
    _on_rank0(comm, lambda: write_levels(run_dir / LEVELS_FILE, frames))
    _on_rank0(comm, lambda: write_profiles(run_dir / PROFILE_FILE, frames))
    if run.case.output.plots and outcome.history:  # on rank 0; a failure raises on all
        _on_rank0(comm, lambda: _plots(run, outcome, frames, run_dir))


def drape_summary(run, outcome, setup_time: float, frames=None) -> dict:
    """The ``summary.json`` entries both drape solvers write: status and reason, the final
    state, the largest tow strain and tool penetration (against the tow thickness), the
    energy shares of the punch work, the holder margin (and the penetration where the
    blank's edge first entered the opening, null if it never did), the draw-in at the end (with the
    kinematic draw-in of the diagonal tows' corners,
    :func:`~..post.theory.diagonal_tow_drawin`), the largest wrinkling indicator, the
    symmetry errors (:meth:`~.drape.Drape.symmetry_errors`), counts (with the rejected
    load steps by reason), timings, mesh, units
    and the case; with ``frames`` (rank 0's output levels), the shear on the punch against
    the pin-jointed net at each level (``shear_vs_pin_jointed``,
    :func:`~..post.shear_profile.profile_summary`). ``run`` is the
    :class:`~.drape.Drape` (the explicit run's own one). Collective.
    """
    from .drape import edge_entered_opening_at

    case, comm = run.case, run.comm
    last = outcome.history[-1] if outcome.history else {}
    work = last.get("punch_work", 0.0)
    max_pen = max((r["max_tool_penetration"] for r in outcome.history), default=0.0)
    counts = run.preform.counts()
    bending = run.bending_energy()
    return {
        "case": case.case,
        "status": outcome.status,
        "reason": outcome.reason,
        "final_penetration": outcome.final_elongation,
        "final_punch_force": last.get("punch_force"),
        "final_pole_half_angle": last.get("pole_half_angle"),
        "final_max_shear_angle": last.get("max_shear_angle"),
        "max_tow_strain": max((r["max_tow_strain"] for r in outcome.history), default=None),
        "max_tool_penetration": max_pen,
        "penetration_below_tow_thickness": bool(max_pen < case.tows.thickness),
        "contact_penalty_psi_per_in": run.penalty,
        "holder_pressure_psi": case.tools.holder_pressure,
        "holder_clamp_in": run.holder_clamp,
        "holder_margin": run.holder_margin(),
        "edge_entered_opening_at": edge_entered_opening_at(outcome.history),
        "drawin": _drawin(run, outcome, last),
        "max_wrinkling": max((r["wrinkling"] for r in outcome.history), default=None),
        "symmetry_errors": run.symmetry_errors(),
        # per output level and set (the blank's x axis, its diagonal, every crossing on
        # the punch): the shear there against the pin-jointed net on a sphere of the
        # punch's radius, deg
        "shear_vs_pin_jointed": _on_rank0(comm, lambda: profile_summary(frames or [])),
        "bending_energy": bending,
        "bending_energy_share": (bending / work) if work > 0 else None,
        "kinetic_energy_share": (last.get("kinetic_energy", 0.0) / work) if work > 0 else None,
        "dissipated_energy_share": (
            (last.get("dissipated_energy", 0.0) / work) if work > 0 else None
        ),
        "max_kinetic_energy_share_after_first_output_level": _ke_share(outcome.history, case),
        "steps": outcome.steps,
        "attempts": outcome.attempts,
        # why load steps were cut back, counted by reason (in this process: a restarted
        # run counts from its restart; the explicit solver has none)
        "rejected_steps": dict(outcome.rejections),
        # Newton updates that solver.contact_step_limit scaled back (in this process; 0
        # for the explicit solver)
        "scaled_newton_updates": run.newton.scaled_updates,
        # the quarter of the blank Newton assembles (solver.fundamental_domain; None: the
        # whole blank): 0 left of the centre, 1 below, 2 above, 3 right of it, the one
        # the ranks share the most evenly (serially 0); it depends on the partition
        "fundamental_quarter": _quarter(run),
        "wall_time": outcome.wall_time,
        "setup_time": setup_time,
        "time_assembling_residual": run.system.timers["residual"],
        "mesh": {"shells": counts["shells"], "trusses": counts["trusses"]},
        "mpi_ranks": comm.size,
        "units": {**UNITS, "energy": "lbf·in", "penetration": "in"},
        "version": __version__,
        "parameters": case_to_dict(case),
    }


def _drawin(run, outcome, last) -> dict:
    """The final draw-in (in) of the edge midpoints and the corners, and the corner
    draw-in an inextensible diagonal tow needs at the final penetration."""
    d = outcome.final_elongation
    kinematic = run.kinematic_corner_drawin(d) if d > 0 else None
    return {
        "edge_midpoints": last.get("drawin_edge"),
        "corners_on_tows": last.get("drawin_corner_tow"),
        "corners_free": last.get("drawin_corner_free"),
        "corners_on_tows_kinematic": kinematic,
    }


def _ke_share(history, case) -> float | None:
    """Largest kinetic energy / punch work from the first output level on."""
    first = case.loading.levels()[0]
    shares = [
        r["kinetic_energy"] / r["punch_work"]
        for r in history
        if r["penetration"] >= first - 1e-12 and r["punch_work"] > 0
    ]
    return max(shares) if shares else None


def _plots(run, outcome, frames, run_dir: Path):
    from ..post.drape_plots import drape_title, draw_drape_pictures

    hist = {k: np.array([r[k] for r in outcome.history]) for k in outcome.history[0]}
    title = drape_title(run.case, outcome.status)
    draw_drape_pictures(hist, frames, run.case.tools.punch_radius, run_dir, title)


def _quarter(run) -> int | None:
    """The index of the quarter of the blank Newton assembles, or None (whole blank)."""
    domain = getattr(run, "domain", None)
    return None if domain is None else int(domain.order)
