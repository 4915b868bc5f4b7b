"""The thesis' bias-extension (uniaxial) test, run implicitly.

Set-up (BRIEF §4, thesis §3.2 and §3.4): a 16 × 8 in ±45° checkerboard (cell 1/6 in:
4608 shells + 4608 trusses), every node fixed out of plane, the two short ends clamped
(fixed transversely) and pulled apart by equal and opposite axial displacements
±d/2, d = elongation · L, incrementally.

Each converged step appends one row to ``history.csv``:

=====================  ==========================================================
column                 meaning (units)
=====================  ==========================================================
step                   converged step number
elongation             d / L (fraction)
displacement           end-to-end extension d (in)
force                  axial reaction at the clamp x = L (lbf)
center_half_angle      half fiber angle averaged over the crossings of the central
                       region (deg)
newton_iterations      Newton iterations of the step
min_jacobian           smallest corner area ratio over all quads (convex iff > 0)
min_qp_jacobian        smallest area ratio J = √det C at the quadrature points
max_sliding            largest crossing sliding (in)
max_stage              highest transition-medium stage reached
attempts               load attempts of the step (1 + cut-backs)
wall_time              seconds since the start of the load loop
=====================  ==========================================================

A step is accepted only if Newton converged (reason checked) *and* every quad is still
convex and J ≥ ``solver.min_qp_jacobian`` at every quadrature point; otherwise the step
is cut back from the last converged state. When the increment falls below
``loading.min_step`` the run stops: ``limit`` when the last converged state is at the
discrete model's kinematic limit (a quad about to turn non-convex: smallest corner
area ratio below ``LIMIT_JACOBIAN`` or a rejected non-convex state), ``failed``
otherwise. No state past the limit is ever written.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
import time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from .. import (
    compat,
    tags,
)
from ..materials.tow import TowSection
from ..materials.transition_medium import TransitionMedium
from ..mesh import load_preform
from ..post.measures import corner_jacobians, crossing_sliding
from ..solver.newton import LINEAR_SOLVERS, REDUCED_MUMPS, NewtonSolver
from ..solver.stepping import StepControl
from ..solver.system import CoupledSystem, Dirichlet

import dolfinx.fem as fem  # isort: skip

__all__ = ["HISTORY_COLUMNS", "LIMIT_JACOBIAN", "BiasExtension", "RunOutcome"]

log = logging.getLogger(__name__)

HISTORY_COLUMNS = [
    "step",
    "elongation",
    "displacement",
    "force",
    "center_half_angle",
    "newton_iterations",
    "min_jacobian",
    "min_qp_jacobian",
    "max_sliding",
    "max_stage",
    "attempts",
    "wall_time",
]

#: Below this smallest corner area ratio a quad counts as at the kinematic limit when the
#: load can no longer be advanced (it is about to turn non-convex).
LIMIT_JACOBIAN = 0.1


@dataclass
class RunOutcome:
    status: str  # completed | limit | failed
    reason: str
    final_elongation: float
    steps: int
    newton_iterations: int
    attempts: int
    wall_time: float
    history: list[dict] = field(default_factory=list)
    #: why load steps were rejected (cut back), counted by reason with the iteration
    #: count taken out (since the run, or its restart, began)
    rejections: dict[str, int] = field(default_factory=dict)


def count_rejection(rejections: dict[str, int], why: str):
    """Count one rejected step under its reason, ``after N iterations`` made generic."""
    key = re.sub(r"after \d+ iterations", "after N iterations", why)
    rejections[key] = rejections.get(key, 0) + 1


class BiasExtension:
    """The bias-extension case built from a validated case model (see ``config``)."""

    def __init__(self, case, comm: MPI.Comm = MPI.COMM_WORLD):
        self.case = case
        self.comm = comm
        spec = case.mesh.spec()
        self.spec = spec
        self.preform = build_checkerboard(spec, comm)
        params = case.medium_parameters()
        section = tow_section(case.tows)
        self.sliding = case.model.formulation == "sliding"
        if self.sliding:
            from ..solver.sliding import SlidingSystem

            self.system = SlidingSystem(
                self.preform,
                lambda mesh: TransitionMedium(mesh, params, stage_rule=case.solver.stage_rule),
                section,
                mip=case.solver.mip,
                k_normal=case.model.k_normal or None,
                k_slide=case.model.k_slide or None,
            )
        else:
            self.system = CoupledSystem(
                self.preform,
                lambda mesh: TransitionMedium(mesh, params, stage_rule=case.solver.stage_rule),
                section,
                mip=case.solver.mip,
            )
        self._make_bcs()
        self.newton = NewtonSolver(
            self.system,
            newton_options(case.solver),
            stall_iterations=case.solver.stall_iterations,
        )
        self._make_measures()

    # -- set-up ---------------------------------------------------------------------------
    def _make_bcs(self):
        V = self.system.Vs
        pm = self.preform
        L = self.spec.length
        n_blocks = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
        z = 3 * np.arange(n_blocks, dtype=np.int32) + 2
        bcs = [Dirichlet(z, np.zeros(len(z)), np.zeros(len(z)))]
        for tag, sign in ((tags.CLAMP_LEFT, -1.0), (tags.CLAMP_RIGHT, 1.0)):
            facets = pm.membrane_facets.find(tag)
            blocks = fem.locate_dofs_topological(V, 1, facets)
            x, y = 3 * blocks, 3 * blocks + 1
            bcs.append(Dirichlet(x, np.zeros(len(x)), np.full(len(x), sign * L / 2)))
            bcs.append(Dirichlet(y, np.zeros(len(y)), np.zeros(len(y))))
            if tag == tags.CLAMP_RIGHT:
                n_owned = V.dofmap.index_map.size_local
                self._right_x = x[blocks < n_owned]
        if not self.sliding:
            self.system.set_dirichlet(bcs)
            return
        # sliding tows: their ends are gripped by the clamps too, and they stay in plane
        Vt = self.system.Vt
        nt = Vt.dofmap.index_map.size_local + Vt.dofmap.index_map.num_ghosts
        zt = 3 * np.arange(nt, dtype=np.int32) + 2
        tow_bcs = [Dirichlet(zt, np.zeros(len(zt)), np.zeros(len(zt)))]
        right_t = np.empty(0, np.int64)
        for x0, sign in ((0.0, -1.0), (L, 1.0)):
            blocks = fem.locate_dofs_geometrical(Vt, lambda X, x0=x0: np.isclose(X[0], x0))
            bx, by = 3 * blocks, 3 * blocks + 1
            tow_bcs.append(Dirichlet(bx, np.zeros(len(bx)), np.full(len(bx), sign * L / 2)))
            tow_bcs.append(Dirichlet(by, np.zeros(len(by)), np.zeros(len(by))))
            if sign > 0:
                right_t = bx[blocks < Vt.dofmap.index_map.size_local]
        self.system.set_dirichlet(bcs, tow_bcs)
        self._right_x = np.concatenate(
            [self.system.membrane_rows(self._right_x), self.system.tow_rows(right_t)]
        )

    def _make_measures(self):
        from ..post.fiber_angle import fiber_angle_field

        pm = self.preform
        mesh = pm.membrane
        D0 = fem.functionspace(mesh, ("DG", 0))
        self.angle = fem.Function(D0, name="fiber_angle")
        if self.sliding:  # the angle between the tows, not between the quad's diagonals
            self._fiber_angle = lambda: fiber_angle_field(
                pm, self.system.tows_on_membrane(), out=self.angle
            )
        else:
            self._fiber_angle = lambda: fiber_angle_field(pm, self.system.u, out=self.angle)
        # the central region: crossings whose reference centroid is within c of the centre
        X = mesh.geometry.x[compat.geometry_dofmap(mesh)].mean(axis=1)
        c = max(0.5, 1.5 * self.spec.hx, 1.5 * self.spec.hy)
        centre = np.array([self.spec.length / 2, self.spec.width / 2])
        near = np.all(np.abs(X[:, :2] - centre) <= c, axis=1)
        n_local = mesh.topology.index_map(2).size_local
        crossing = np.zeros(len(X), bool)
        crossing[pm.membrane_cells.find(tags.CROSSING_SHELL)] = True
        self._central = np.flatnonzero(near & crossing & (np.arange(len(X)) < n_local))
        if self.comm.allreduce(len(self._central)) == 0:
            raise RuntimeError("no crossing in the central region")

    # -- measures -------------------------------------------------------------------------
    def _tow_center_half_angle(self) -> float:
        """Half angle between the mean current directions of the + and − tow segments
        whose reference midpoints lie in the central region (sliding model: the tows are
        no longer the quads' diagonals)."""
        from ..post.measures import cell_node_positions

        tm = self.preform.tows
        n = tm.topology.index_map(1).size_local
        X, x = cell_node_positions(tm, self.system.u_t)
        X, x = X[:n], x[:n]
        mid = X.mean(axis=1)[:, :2]
        c = max(0.5, 1.5 * self.spec.hx, 1.5 * self.spec.hy)
        centre = np.array([self.spec.length / 2, self.spec.width / 2])
        near = np.all(np.abs(mid - centre) <= c, axis=1)
        fam = np.zeros(len(X), np.int32)
        fam[self.preform.tow_cells.indices[self.preform.tow_cells.indices < n]] = (
            self.preform.tow_cells.values[self.preform.tow_cells.indices < n]
        )
        d = x[:, 1] - x[:, 0]
        d *= np.sign(d[:, :1] + 1e-300)  # along +x
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        sums = []
        for f in (tags.TOW_PLUS, tags.TOW_MINUS):
            local = d[near & (fam == f)].sum(axis=0)
            sums.append(self.comm.allreduce(local, op=MPI.SUM))
        a, b = sums
        cosang = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
        return 0.5 * math.degrees(math.acos(max(-1.0, min(1.0, cosang))))

    def measures(self) -> dict[str, float]:
        comm = self.comm
        sys_ = self.system
        force = sys_.reaction(self._right_x)
        self._fiber_angle()
        if self.sliding:
            centre_half = self._tow_center_half_angle()
        else:
            vals = self.angle.x.array[self._central]
            s, n = comm.allreduce(float(vals.sum())), comm.allreduce(len(vals))
            centre_half = 0.5 * s / n
        mesh = self.preform.membrane
        n_local = mesh.topology.index_map(2).size_local
        cj = corner_jacobians(mesh, sys_.u)[:n_local]
        if self.sliding:
            sl = sys_.tie_sliding()  # distance slid along the tows (in)
        else:
            sl = crossing_sliding(mesh, sys_.u)[:n_local]
        return {
            "force": force,
            "center_half_angle": centre_half,
            "min_jacobian": comm.allreduce(float(cj.min()) if cj.size else np.inf, op=MPI.MIN),
            "min_qp_jacobian": comm.allreduce(sys_.medium.min_area_ratio(), op=MPI.MIN),
            "max_sliding": comm.allreduce(float(sl.max()) if sl.size else 0.0, op=MPI.MAX),
            "max_stage": comm.allreduce(
                float(sys_.medium.stage_n.x.array.max())
                if sys_.medium.stage_n.x.array.size
                else 1.0,
                op=MPI.MAX,
            ),
        }

    def _valid(self) -> tuple[bool, str, float]:
        """Is the current (converged trial) state admissible?"""
        mesh = self.preform.membrane
        n_local = mesh.topology.index_map(2).size_local
        cj = corner_jacobians(mesh, self.system.u)[:n_local]
        min_cj = self.comm.allreduce(float(cj.min()) if cj.size else np.inf, op=MPI.MIN)
        min_qp = self.comm.allreduce(self.system.medium.min_area_ratio(), op=MPI.MIN)
        # non-finite values (a NaN compares false with everything): a failed step
        force = self.system.reaction(self._right_x)
        if not all(math.isfinite(v) for v in (min_cj, min_qp, force)):
            values = {"min_jacobian": min_cj, "min_qp_jacobian": min_qp, "force": force}
            bad = ", ".join(n for n, v in values.items() if not math.isfinite(v))
            return False, f"non-finite {bad} in the Newton solution", 1.0
        if min_cj <= 0.0:
            return False, f"a quad turned non-convex (corner area ratio {min_cj:.3g})", min_cj
        if min_qp < self.case.solver.min_qp_jacobian:
            return False, f"area ratio {min_qp:.3g} < solver.min_qp_jacobian at a point", min_cj
        return True, "", min_cj

    # -- the load loop --------------------------------------------------------------------
    def run(self, on_step=None, *, resume=None, checkpoint=None) -> RunOutcome:
        """Run the load loop; ``on_step(row, fields_due)`` is called after each converged
        step (write history rows and fields there). Returns the outcome.

        ``checkpoint(run, state, u_n, u_nm1)`` is called after ``on_step`` with the loop
        state (:class:`~dolfinx_preform.checkpoint.LoopState`) and the last two converged
        vectors; ``resume`` is a state from :func:`~dolfinx_preform.checkpoint.restore`
        to go on from (its vectors and the medium's history already in place)."""
        case, sys_ = self.case, self.system
        ld = case.loading
        ctl = StepControl(
            end=ld.max_elongation,
            initial=ld.initial_step,
            min_step=ld.min_step,
            max_step=ld.max_step,
            growth=case.solver.growth,
            cutback=case.solver.cutback,
            easy_iterations=case.solver.easy_iterations,
            milestones=list(ld.levels()),
        )
        x = sys_.create_vector()
        u_n = x.copy()  # last converged
        u_nm1 = x.copy()  # the one before (for the secant predictor)
        load_nm1 = 0.0
        t0 = time.perf_counter()
        step, total_its, attempts_total = 0, 0, 0
        history: list[dict] = []
        rejections: dict[str, int] = {}
        last_reason = ""
        last_min_cj = 1.0
        if resume is not None:  # go on from a checkpoint
            resume.vectors[0].copy(u_n)
            resume.vectors[1].copy(u_nm1)
            load_nm1 = resume.load_nm1
            ctl.load, ctl.step = resume.load, resume.increment
            step, total_its = resume.step, resume.newton_iterations
            attempts_total = resume.attempts
            history = list(resume.history)
            last_min_cj = resume.last_min_jacobian
            t0 -= resume.wall_time
        status, reason = "completed", f"reached elongation {ld.max_elongation:g}"
        attempts = 0
        predictor = True
        while not ctl.done:
            target = ctl.next_target()
            attempts += 1
            attempts_total += 1
            # predictor: secant extrapolation from the last two converged states
            u_n.copy(x)
            if predictor and step > 0 and ctl.load > load_nm1:
                x.axpy((target - ctl.load) / (ctl.load - load_nm1), u_n - u_nm1)
            sys_.apply_bc_values(x, target)
            res, ok, why = solve_step(self.newton, sys_, x, case.solver.stage_passes, self.comm)
            total_its += res.iterations
            suggested = None
            if ok:
                sys_.store(x)
                ok, why, trial_cj = self._valid()
                if not ok and trial_cj < last_min_cj:
                    # secant estimate of the load where the smallest corner area ratio
                    # reaches zero; aim at 70 % of the way there
                    frac = last_min_cj / (last_min_cj - trial_cj)
                    suggested = 0.7 * frac * (target - ctl.load)
            if not ok:
                last_reason = why
                count_rejection(rejections, why)
                log.info("step to %.5f rejected: %s", target, why)
                predictor = False
                if not ctl.reject(suggested):
                    if "non-convex" in why or "area ratio" in why or last_min_cj < LIMIT_JACOBIAN:
                        status = "limit"
                        reason = (
                            f"kinematic limit of the discrete model at elongation {ctl.load:.5g}: "
                            f"no admissible step beyond it down to {ld.min_step:g} ({last_reason}; "
                            f"smallest corner area ratio at the limit {last_min_cj:.3g})"
                        )
                    else:
                        status = "failed"
                        reason = f"step below loading.min_step at {ctl.load:.5g}: {last_reason}"
                    break
                continue
            # accepted: commit history, measure, report
            sys_.medium.commit()
            u_n.copy(u_nm1)
            load_nm1 = ctl.load
            x.copy(u_n)
            ctl.accept(target, res.iterations)
            predictor = True
            step += 1
            m = self.measures()
            last_min_cj = m["min_jacobian"]
            row = {
                "step": step,
                "elongation": target,
                "displacement": target * self.spec.length,
                "force": m["force"],
                "center_half_angle": m["center_half_angle"],
                "newton_iterations": res.iterations,
                "min_jacobian": m["min_jacobian"],
                "min_qp_jacobian": m["min_qp_jacobian"],
                "max_sliding": m["max_sliding"],
                "max_stage": m["max_stage"],
                "attempts": attempts,
                "wall_time": time.perf_counter() - t0,
            }
            attempts = 0
            history.append(row)
            log.info(
                "step %d: elongation %.4f, force %.4g lbf, centre half angle %.2f deg, "
                "%d iterations, min corner J %.3g",
                step, target, row["force"], row["center_half_angle"], res.iterations,
                row["min_jacobian"],
            )  # fmt: skip
            if on_step is not None:
                on_step(row, ctl.is_milestone(target), res)
            if checkpoint is not None:
                from ..checkpoint import LoopState

                state = LoopState(
                    step=step,
                    load=ctl.load,
                    increment=ctl.step,
                    load_nm1=load_nm1,
                    newton_iterations=total_its,
                    attempts=attempts_total,
                    wall_time=row["wall_time"],
                    last_min_jacobian=last_min_cj,
                    history=history,
                )
                checkpoint(self, state, u_n, u_nm1)
        # leave u at the last converged state
        sys_.store(u_n)
        return RunOutcome(
            status=status,
            reason=reason,
            final_elongation=ctl.load,
            steps=step,
            newton_iterations=total_its,
            attempts=attempts_total,
            wall_time=time.perf_counter() - t0,
            history=history,
            rejections=rejections,
        )


def build_checkerboard(spec, comm: MPI.Comm, ghost_facets: bool = False):
    """The membrane and tow meshes of the checkerboard ``spec`` (gmsh on rank 0);
    ``ghost_facets``: see :func:`~..mesh.load_preform`."""
    from ..geometry import checkerboard_model, gmsh_session

    with contextlib.ExitStack() as stack:
        if comm.rank == 0:
            stack.enter_context(gmsh_session())
        checkerboard_model(spec, comm=comm)
        return load_preform(None, comm, ghost_facets=ghost_facets)


def tow_section(tows) -> TowSection:
    """The tow section of a case's ``tows`` table."""
    return TowSection(E=tows.E, width=tows.width, thickness=tows.thickness, shape=tows.section)


def newton_options(solver, reduced: bool = False) -> dict:
    """PETSc options of a case's ``solver`` table: the linear solver's set (with MUMPS on
    a ``reduced`` system: :data:`~..solver.newton.REDUCED_MUMPS`), Newton's iteration
    limit and tolerances, then the user's ``petsc_options``."""
    linear = LINEAR_SOLVERS[solver.linear_solver]
    if reduced and solver.linear_solver == "mumps":
        linear = REDUCED_MUMPS
    return {
        **linear,
        "snes_max_it": solver.max_iterations,
        "snes_rtol": solver.rtol,
        "snes_atol": solver.atol,
        **solver.petsc_options,
    }


def solve_step(newton, system, x, stage_passes: int, comm: MPI.Comm):
    """Newton on one load step from x (the load already applied), then the stage rule.

    The increment's stage follows its end strain (the subroutine's rule): the step is
    re-solved, at most ``stage_passes`` times, while points change stage. Returns
    ``(result, ok, why)``; ``result.iterations`` counts every pass.
    """
    system.tow.start_step()
    system.medium.reset_step_stage()
    res = newton.solve(x)
    ok, why = res.converged, f"Newton: {res.reason} after {res.iterations} iterations"
    for _ in range(stage_passes):
        if not ok:
            break
        system.store(x)
        if comm.allreduce(system.medium.update_step_stage()) == 0:
            break
        system.tow.start_step()
        again = newton.solve(x)
        res.iterations += again.iterations
        ok = again.converged
        why = f"Newton (stage update): {again.reason} after {again.iterations} iterations"
    return res, ok, why
