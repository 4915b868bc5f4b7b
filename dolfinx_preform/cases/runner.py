"""Run a case into a run directory: history, summary, fields, plots.

``DIR/history.csv``   one row per converged step, appended and fsync'ed as the run goes;
``DIR/summary.json``  status (completed | limit | failed) with its reason, final load,
                      step and iteration counts, wall time, timing split, units, the case;
``DIR/case.toml``     the resolved case (re-run it with ``--config DIR/case.toml``);
``DIR/final_state.npz`` the last converged state as numpy arrays (``post.final_state``);
``DIR/fields/``       VTX (or XDMF) per output step: displacement; fiber angle, stage,
                      shear strain (the sliding indicator), sliding, zone per cell;
``DIR/*.png``         force and centre angle vs elongation, deformed shapes;
``DIR/energy.csv``    explicit runs (``solver.method = "explicit"``): the energies
                      (see ``cases/explicit_run.py``).

Units: inch, lbf, s, psi; angles in degrees; elongation as a fraction of L.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from .. import __version__, compat, tags
from ..config import case_to_dict, case_to_toml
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

__all__ = ["UNITS", "run_case"]

log = logging.getLogger(__name__)

UNITS = {
    "length": "in",
    "force": "lbf",
    "stress": "psi",
    "time": "s",
    "angle": "deg",
    "elongation": "fraction of the specimen length",
}


class _CellFields:
    """DG0 fields per output step (fiber angle, stage, shear strain, sliding, zone)."""

    def __init__(self, run):
        import dolfinx.fem as fem

        from ..post.measures import crossing_sliding

        self.run = run
        mesh = run.preform.membrane
        D0 = fem.functionspace(mesh, ("DG", 0))
        self.stage = fem.Function(D0, name="stage")
        self.shear = fem.Function(D0, name="shear_strain")
        self.sliding = fem.Function(D0, name="sliding")
        self.zone = fem.Function(D0, name="zone")
        self.angle = run.angle
        medium = run.system.medium
        pts = compat.interpolation_points(D0)
        pts = pts() if callable(pts) else pts
        self._shear_expr = fem.Expression(medium.strain_voigt(run.system.u)[2], pts)
        self._sliding = crossing_sliding
        self.functions = [self.angle, self.stage, self.shear, self.sliding, self.zone]

    def update(self, center_half_angle: float):
        from ..post.theory import zone_of_shear

        run = self.run
        mesh = run.preform.membrane
        nq = 4
        st = run.system.medium.stage_n.x.array.reshape(-1, nq)
        dofs = self.stage.function_space.dofmap.list.ravel()
        self.stage.x.array[dofs] = st.max(axis=1)
        self.shear.interpolate(self._shear_expr)
        self.sliding.x.array[dofs] = self._sliding(mesh, run.system.u)
        theta0 = run.spec.fiber_angle
        central = 2 * theta0 - 2 * center_half_angle
        gamma = 2 * theta0 - self.angle.x.array
        self.zone.x.array[:] = zone_of_shear(gamma, central) if central > 0 else 0.0
        for f in self.functions:
            f.x.scatter_forward()


def _cell_stage(run) -> np.ndarray:
    """The highest converged stage (1, 2, 3) at each local cell's quadrature points."""
    mesh = run.preform.membrane
    nc = mesh.topology.index_map(2).size_local + mesh.topology.index_map(2).num_ghosts
    return run.system.medium.stage_n.x.array.reshape(nc, -1).max(axis=1)


def _gather_frame(run, values) -> dict | None:
    """Deformed cell corners and one value per cell, on rank 0 (for pictures)."""
    from ..post.measures import cell_node_positions

    mesh = run.preform.membrane
    n = mesh.topology.index_map(2).size_local
    _, x = cell_node_positions(mesh, run.system.u)
    orig = mesh.topology.original_cell_index[:n]
    kind = np.zeros(len(x), np.int32)
    kind[run.preform.membrane_cells.indices] = run.preform.membrane_cells.values
    parts = mesh.comm.gather((orig, x[:n], values[:n], kind[:n]), root=0)
    if mesh.comm.rank != 0:
        return None
    orig = np.concatenate([p[0] for p in parts])
    order = np.argsort(orig)
    x = np.concatenate([p[1] for p in parts])[order][:, [0, 1, 3, 2]]  # cyclic corners
    vals = np.concatenate([p[2] for p in parts])[order]
    kind = np.concatenate([p[3] for p in parts])[order]
    nc = len(x)
    quads = np.arange(4 * nc).reshape(nc, 4)
    cross = np.flatnonzero(kind == tags.CROSSING_SHELL)
    tows = np.concatenate([quads[cross][:, [0, 2]], quads[cross][:, [1, 3]]])
    fam = np.concatenate([np.full(len(cross), tags.TOW_PLUS), np.full(len(cross), tags.TOW_MINUS)])
    return {
        "nodes_xy": x.reshape(-1, 3)[:, :2],
        "quads": quads,
        "values": vals,
        "tows": tows,
        "tow_family": fam,
    }


def run_case(case, out, comm=MPI.COMM_WORLD, *, restart: bool = False, on_step=None):
    """Run ``case`` (a validated case model) into the directory ``out``.

    Returns ``(outcome, run_dir)``; the outcome's ``status`` is ``completed``, ``limit``
    or ``failed``. Bad inputs raise :class:`~dolfinx_preform.exceptions.InputError`
    before anything is written; the directory is removed again if this call made it and
    nothing that looks like a result was written.
    """
    from ..checkpoint import Checkpointer
    from .bias_extension import HISTORY_COLUMNS, BiasExtension

    if case.case == "drape":
        from .drape_runner import run_drape

        return run_drape(case, out, comm, restart=restart, on_step=on_step)
    resume_from = None
    if restart:  # a checkpoint of the same case, or one line and nothing written
        from .restart import check_restart

        resume_from = check_restart(out, case, comm)
    run_dir = prepare_run_directory(out, comm, restart=restart)
    explicit = None
    try:
        t_setup = time.perf_counter()
        if case.solver.method == "explicit":
            from .explicit_run import ExplicitRun

            explicit = ExplicitRun(case, comm)  # same case set-up, central differences
            run = explicit.case_run
        else:
            run = BiasExtension(case, comm)
        t_setup = time.perf_counter() - t_setup
    except BaseException:
        discard_if_empty(run_dir, run_dir.created, comm)
        raise
    resume = None
    fields_dir = Path(run_dir) / "fields"
    if resume_from is not None and explicit is not None:
        resume = explicit.resume(run_dir, resume_from)
        fields_dir = fields_dir / f"restart-step{resume.step:06d}"
    elif resume_from is not None:
        from .restart import resume_run

        resume = resume_run(run, run_dir, resume_from, HISTORY_COLUMNS)
        fields_dir = fields_dir / f"restart-step{resume.step:06d}"
    cells = _CellFields(run)
    frames: list[dict] = list(resume.frames) if resume is not None else []
    out_cfg = case.output
    writer = None
    if out_cfg.fields:
        from ..post.fields import FieldWriter

        writer = FieldWriter(
            comm, fields_dir, [run.system.u], cells.functions, out_cfg.field_format
        )
    checkpointer = Checkpointer(run_dir, out_cfg.checkpoint_every, case_to_dict(case), comm)

    def checkpoint(run_, state, u_n, u_nm1):
        state.frames = frames
        checkpointer(run_, state, u_n, u_nm1)

    history_path = Path(run_dir) / HISTORY_FILE
    with HistoryWriter(history_path, HISTORY_COLUMNS, comm) as history:
        if comm.rank == 0:
            (Path(run_dir) / "case.toml").write_text(case_to_toml(case))

        def step_done(row, milestone, newton):
            history.append(row)
            due = milestone or row["step"] % out_cfg.every == 0
            if due:
                cells.update(row["center_half_angle"])
                if writer is not None:
                    writer.write(row["elongation"])
            if milestone and out_cfg.plots:
                frame = _gather_frame(run, run.angle.x.array * 0.5)
                stages = _gather_frame(run, _cell_stage(run))
                if frame is not None:
                    frame["elongation"] = row["elongation"]
                    frame["stage"] = stages["values"]
                    frames.append(frame)
            if on_step is not None:
                on_step(row, milestone, newton)

        try:
            if explicit is not None:
                outcome = explicit.run(run_dir, step_done, frames=frames)
            else:
                outcome = run.run(on_step=step_done, resume=resume, checkpoint=checkpoint)
        finally:
            if writer is not None:
                writer.close()
    if outcome.history:  # the last converged state as numpy arrays
        from ..post.final_state import FINAL_STATE_FILE, write_final_state

        write_final_state(run, Path(run_dir) / FINAL_STATE_FILE, outcome.final_elongation)
    summary = {
        "case": case.case,
        "status": outcome.status,
        "reason": outcome.reason,
        "final_elongation": outcome.final_elongation,
        "final_displacement": outcome.final_elongation * run.spec.length,
        "final_force": outcome.history[-1]["force"] if outcome.history else None,
        "steps": outcome.steps,
        "newton_iterations": outcome.newton_iterations,
        "attempts": outcome.attempts,
        "wall_time": outcome.wall_time,
        "setup_time": t_setup,
        "time_in_newton": run.newton.solve_time,
        "time_assembling_residual": run.system.timers["residual"],
        "time_assembling_jacobian": run.system.timers["jacobian"],
        "mesh": {
            "shells": run.preform.counts()["shells"],
            "trusses": run.preform.counts()["trusses"],
        },
        "mpi_ranks": comm.size,
        "restarted_from_step": resume.step if resume is not None else None,
        "units": UNITS,
        "version": __version__,
        "parameters": case_to_dict(case),
    }
    if explicit is not None:
        summary["explicit"] = explicit.summary()
    write_json_atomic(Path(run_dir) / SUMMARY_FILE, summary, comm)
    if out_cfg.plots and outcome.history:  # on rank 0; a failure raises on every rank
        _on_rank0(comm, lambda: _plots(run, outcome, frames, Path(run_dir)))
    release_run(run, explicit, comm=comm)  # a study's runs leave no PETSc objects behind
    return outcome, run_dir


def _plots(run, outcome, frames, run_dir: Path):
    from ..post.plots import plot_center_angle, plot_deformed_series, plot_force_elongation

    hist = {
        k: np.array([r[k] for r in outcome.history])
        for k in ("elongation", "force", "center_half_angle")
    }
    spec = run.spec
    title = (
        f"bias extension {spec.length:g} × {spec.width:g} in, cell {spec.hx:.4g} in: "
        f"{outcome.status}"
    )
    plot_force_elongation(hist, run_dir / "force.png", title=title)
    params = run.case.medium_parameters()
    th = params.jamming_half_angles(spec.fiber_angle)
    plot_center_angle(
        hist,
        run_dir / "center_angle.png",
        length=spec.length,
        width=spec.width,
        initial_half_angle=spec.fiber_angle,
        title=title,
        jamming_half_angles=th,
    )
    # the deformed series coloured by half fiber angle, and by the medium's stage
    series = (
        ("values", "deformed.png", {"label": "half fiber angle (deg)"}),
        (
            "stage",
            "stages.png",
            {
                "label": "transition-medium stage (1 friction, 2 jamming, 3 sliding)",
                "cmap": "plasma",
                "vmin": 1.0,
                "vmax": 3.0,
            },
        ),
    )
    for key, name, style in series:
        if not frames or not all(key in f for f in frames):
            continue
        f0 = frames[0]
        plot_deformed_series(
            [
                {"nodes_xy": f["nodes_xy"], "values": f[key], "elongation": f["elongation"]}
                for f in frames
            ],
            run_dir / name,
            quads=f0["quads"],
            tows=f0["tows"],
            tow_family=f0["tow_family"],
            title=title,
            **style,
        )
