"""The thesis' unit-cell comparison (§2.4 and §3.4.1–3.4.3), rerun implicitly.

Three bias-extension runs with the load loop of :class:`.bias_extension.BiasExtension`
(same boundary conditions: every node fixed out of plane, the clamped ends fixed
transversely and pulled apart; adaptive steps; a step counts only if Newton converged
and every quad is convex):

* **rack-edge pinned**, ±50°, 8 × 4 in (:func:`~..geometry.unit_cells.rack_edge_arrays`)
  with the Mooney–Rivlin shell law (:mod:`..materials.mooney_rivlin`): the thesis tuned
  it to jam at an 18° centre half angle, jamming "starts at around 30 % overall
  elongation" (§3.4.1, Fig. 39);
* **tongue and groove**, ±45°, 16 × 8 in (:func:`~..geometry.unit_cells.
  tongue_groove_arrays`) with the transition medium: the thesis saw "varying normal
  strain ε_xx along the Y direction ... in the first column the elements experience
  increasing compressive strain along the negative Y direction, whereas in the next
  column of elements it is the other way around" (§3.4.2, Fig. 42) and dropped it;
* **checkerboard**, the same specimen and law: free of that mode (§2.4.4).

Measures (all in the JSON the benchmark writes):

* *jamming* of the pinned run, defined as the thesis describes its curve ("the initial
  part of the curve represents the inter tow friction and the final part represents
  post jamming behavior; the intermediate part between the two straight lines ..."): the
  **knee** is the intersection of two straight lines fitted (least squares) to the first
  and the last ``KNEE_FRACTION`` of the force–elongation curve; the *jamming angle* is
  the centre half angle at the knee's elongation. Reported with it: the elongation where
  the tangent stiffness dF/de first exceeds ``STIFFENING_RATIO`` times its initial value
  and the centre angle there, and the ratio of the final to the initial stiffness;
* the **ε_xx profile**: ε_xx = ln λ_x, the log stretch along x at each quad's centre, on
  the axis-aligned grids (tongue and groove, checkerboard), at the comparison elongation.
  Per column of quads (index i along x) it is a profile along y. Over the central box
  |x − L/2| <= W/4, |y − W/2| <= W/4 (inside the zone of pure shear, where a uniform
  field is expected): ``column_spread`` is the range (max − min) of ε_xx along y within a
  column, averaged over the box's columns, relative to the mean ε_xx; ``oscillation`` is
  the RMS of the column-to-column second difference ε(i−1) − 2ε(i) + ε(i+1) relative to
  the mean ε_xx (~0 for a field smooth across columns); ``column_alternation`` is the
  mean correlation coefficient of neighbouring columns' profiles after each column's mean
  is removed: −1 when neighbouring columns vary along y in opposite senses (the thesis'
  observation), +1 when alike, NaN when the profiles are flat (nothing to correlate).

Units: inch, lbf, s, psi; angles in degrees.
"""

from __future__ import annotations

import contextlib
import itertools
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from .. import compat
from ..geometry.checkerboard import CheckerboardSpec
from ..geometry.unit_cells import RackEdgeSpec, TongueGrooveSpec
from ..kinematics import membrane_frame, right_cauchy_green
from ..materials.mooney_rivlin import THESIS_TUNED, MooneyRivlin, MooneyRivlinParameters
from ..materials.transition_medium import TransitionMedium
from ..mesh import load_preform
from ..post.measures import corner_jacobians
from ..results import save_figure
from ..solver.lifetime import release_run
from ..solver.newton import NewtonSolver
from ..solver.system import CoupledSystem
from .bias_extension import BiasExtension, newton_options, tow_section

import dolfinx.fem as fem  # isort: skip
import ufl  # isort: skip

from petsc4py import PETSc  # isort: skip

__all__ = [
    "KNEE_FRACTION",
    "STIFFENING_RATIO",
    "StudySizes",
    "UnitCellBiasExtension",
    "build_preform",
    "column_metrics",
    "jamming",
    "plot_study",
    "run_study",
    "study_sizes",
]

#: Fraction of the elongation range at each end of the force curve that the two knee
#: lines are fitted to.
KNEE_FRACTION = 0.2
#: Tangent-stiffness jump that counts as jamming in the second detector.
STIFFENING_RATIO = 10.0


@dataclass(frozen=True)
class StudySizes:
    """The specimens of one study (full: the thesis' sizes; reduced: for CI)."""

    pinned: RackEdgeSpec
    tongue_groove: TongueGrooveSpec
    checkerboard: CheckerboardSpec
    pinned_elongation: float  # run the pinned model to this elongation (fraction)
    compare_elongation: float  # the ε_xx profiles are taken here (fraction)


def study_sizes(reduced: bool) -> StudySizes:
    """The study's specimens. Full: the thesis' ±50° 8 × 4 in pinned preform as 31 × 13
    rhombus rows (θ0 = 50.01°, see :meth:`RackEdgeSpec.from_counts`) and the 16 × 8 in
    ±45° specimen at h = 1/3 in (the cell at which the tongue-and-groove builder gives the
    thesis' 1223 trusses). Reduced (CI): 12 × 5 rhombus rows (θ0 = 50.19°) and an 8 × 4 in
    specimen at h = 1/3 in."""
    if reduced:
        return StudySizes(
            pinned=RackEdgeSpec.from_counts(8.0, 4.0, 12, 5),  # θ0 = 50.19°
            tongue_groove=TongueGrooveSpec(8.0, 4.0, 1.0 / 3.0),
            checkerboard=CheckerboardSpec(8.0, 4.0, 1.0 / 3.0),
            pinned_elongation=0.4,
            compare_elongation=0.10,
        )
    return StudySizes(
        pinned=RackEdgeSpec.from_counts(8.0, 4.0, 31, 13),
        tongue_groove=TongueGrooveSpec(16.0, 8.0, 1.0 / 3.0),
        checkerboard=CheckerboardSpec(16.0, 8.0, 1.0 / 3.0),
        pinned_elongation=0.4,
        compare_elongation=0.10,
    )


def build_preform(spec, comm: MPI.Comm):
    """Membrane and tow meshes of a checkerboard or unit-cell ``spec`` (gmsh on rank 0)."""
    from ..geometry import checkerboard_model, gmsh_session
    from ..geometry.unit_cells import unit_cell_model

    with contextlib.ExitStack() as stack:
        if comm.rank == 0:
            stack.enter_context(gmsh_session())
        if isinstance(spec, CheckerboardSpec):
            checkerboard_model(spec, comm=comm)
        else:
            unit_cell_model(spec, comm=comm)
        return load_preform(None, comm)


class UnitCellBiasExtension(BiasExtension):
    """A bias-extension run on any of the three unit cells.

    Args:
        case: a validated bias-extension case (its ``tows``, ``medium``, ``loading`` and
            ``solver`` tables are used; its ``mesh`` table is replaced by ``spec``).
        spec: :class:`RackEdgeSpec`, :class:`TongueGrooveSpec` or
            :class:`CheckerboardSpec`.
        law: ``"mooney-rivlin"`` or ``"transition-medium"``.
        mooney_rivlin: the Mooney–Rivlin constants (default :data:`THESIS_TUNED`).
    """

    def __init__(
        self,
        case,
        spec,
        law: str,
        comm: MPI.Comm = MPI.COMM_WORLD,
        mooney_rivlin: MooneyRivlinParameters | None = None,
    ):
        self.case = case
        self.comm = comm
        self.spec = spec
        self.preform = build_preform(spec, comm)
        if law == "mooney-rivlin":
            mr = mooney_rivlin or THESIS_TUNED

            def factory(mesh):
                return MooneyRivlin(mesh, mr)
        elif law == "transition-medium":
            params = case.medium_parameters()
            # the case's stage rule, where the case has one (newer cases do)
            rule = getattr(case.solver, "stage_rule", None)
            kwargs = {} if rule is None else {"stage_rule": rule}

            def factory(mesh):
                return TransitionMedium(mesh, params, **kwargs)
        else:
            raise ValueError(f"unknown law {law!r}")
        self.law = law
        self.sliding = False
        self.system = CoupledSystem(
            self.preform, factory, tow_section(case.tows), mip=case.solver.mip
        )
        if isinstance(spec, TongueGrooveSpec):
            # a tow segment spans two quads: Pᵀ J_t P couples nodes that share no quad and
            # is not inside J_s's pattern; let the first Jacobian add those entries (the
            # pattern is kept from then on)
            self.system.J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        self._make_bcs()
        self.newton = NewtonSolver(
            self.system,
            newton_options(case.solver),
            stall_iterations=case.solver.stall_iterations,
        )
        self._make_measures()

    def _make_measures(self):
        mesh = self.preform.membrane
        D0 = fem.functionspace(mesh, ("DG", 0))
        self.eps_xx = fem.Function(D0, name="eps_xx")
        C = right_cauchy_green(self.system.u, membrane_frame(mesh))
        self._eps_expr = fem.Expression(0.5 * ufl.ln(C[0, 0]), compat.interpolation_points(D0))
        X = mesh.geometry.x[compat.geometry_dofmap(mesh)].mean(axis=1)
        self._n_local = mesh.topology.index_map(2).size_local
        self._centroids = X[: self._n_local, :2]

    def measures(self) -> dict[str, float]:
        comm, sys_ = self.comm, self.system
        cj = corner_jacobians(self.preform.membrane, sys_.u)[: self._n_local]
        return {
            "force": sys_.reaction(self._right_x),
            "center_half_angle": self._tow_center_half_angle(),
            "min_jacobian": comm.allreduce(float(cj.min()) if cj.size else np.inf, op=MPI.MIN),
            "min_qp_jacobian": comm.allreduce(sys_.medium.min_area_ratio(), op=MPI.MIN),
            "max_sliding": 0.0,  # not measured in this study
            "max_stage": comm.allreduce(
                float(sys_.medium.stage_n.x.array.max())
                if sys_.medium.stage_n.x.array.size
                else 1.0,
                op=MPI.MAX,
            ),
        }

    def eps_xx_cells(self) -> np.ndarray | None:
        """(n, 3) rows (x, y, ε_xx) of every quad's reference centre and log stretch along
        x at the current state, gathered on rank 0 (``None`` elsewhere), sorted by x, y."""
        self.eps_xx.interpolate(self._eps_expr)
        vals = self.eps_xx.x.array[self.eps_xx.function_space.dofmap.list[: self._n_local, 0]]
        rows = np.column_stack([self._centroids, vals])
        parts = self.comm.gather(rows, root=0)
        if self.comm.rank != 0:
            return None
        a = np.concatenate(parts)
        return a[np.lexsort((a[:, 1], a[:, 0]))]


def column_metrics(cells: np.ndarray, hx: float, hy: float, length: float, width: float) -> dict:
    """ε_xx profile metrics of an axis-aligned grid (see the module docstring), over the
    central box |x − L/2| <= W/4, |y − W/2| <= W/4 (inside the pure-shear zone).

    Args:
        cells: rows (x, y, ε_xx) of the quad centres (in, in, −).
        hx, hy: cell size (in); length, width: specimen size (in).
    """
    i = np.rint(cells[:, 0] / hx - 0.5).astype(int)
    j = np.rint(cells[:, 1] / hy - 0.5).astype(int)
    nx, ny = i.max() + 1, j.max() + 1
    grid = np.full((nx, ny), np.nan)
    grid[i, j] = cells[:, 2]
    xc = (np.arange(nx) + 0.5) * hx
    yc = (np.arange(ny) + 0.5) * hy
    ci = np.flatnonzero(np.abs(xc - length / 2) <= width / 4 + 1e-9)
    cj = np.flatnonzero(np.abs(yc - width / 2) <= width / 4 + 1e-9)
    if len(ci) < 3 or len(cj) < 2:
        raise ValueError("the central box holds too few quads for the ε_xx profile metrics")
    ci = ci[(ci > 0) & (ci < nx - 1)]
    box = grid[np.ix_(ci, cj)]
    mean = float(box.mean())
    dev = box - box.mean(axis=1, keepdims=True)
    corr = []
    for a, b in itertools.pairwise(dev):
        na, nb = np.linalg.norm(a), np.linalg.norm(b)
        if na > 1e-12 and nb > 1e-12:
            corr.append(float(a @ b / (na * nb)))
    second = grid[np.ix_(ci - 1, cj)] - 2 * box + grid[np.ix_(ci + 1, cj)]
    spread = float(np.mean(box.max(axis=1) - box.min(axis=1)))
    mid = nx // 2
    return {
        "mean_eps_xx": mean,
        "column_spread": spread / abs(mean) if mean else float("nan"),
        "oscillation": float(np.sqrt(np.mean(second**2))) / abs(mean) if mean else float("nan"),
        "column_alternation": float(np.mean(corr)) if corr else float("nan"),
        "box_quads": int(box.size),
        "central_columns": {
            "x": [float(xc[mid - 1]), float(xc[mid])],
            "y": yc.tolist(),
            "eps_xx": [grid[mid - 1].tolist(), grid[mid].tolist()],
        },
    }


def jamming(elongation, force, angle) -> dict:
    """Jamming of a force–elongation curve (see the module docstring): the knee of the
    two straight lines and the stiffening-ratio detector, with the centre half angle
    (deg) interpolated at each. Inputs are arrays over converged steps, the origin
    (0, 0, θ0) first."""
    e, f, a = (np.asarray(v, float) for v in (elongation, force, angle))
    top = e[-1]
    first = e <= KNEE_FRACTION * top
    last = e >= (1.0 - KNEE_FRACTION) * top
    if first.sum() < 2 or last.sum() < 2:
        raise ValueError("too few steps at the ends of the curve to fit the knee lines")
    k1, b1 = np.polyfit(e[first], f[first], 1)
    k2, b2 = np.polyfit(e[last], f[last], 1)
    e_knee = (b1 - b2) / (k2 - k1)
    slope = np.diff(f) / np.diff(e)
    e_mid = 0.5 * (e[1:] + e[:-1])
    k0 = slope[0]
    jump = np.flatnonzero(slope > STIFFENING_RATIO * k0)
    e_jump = float(e_mid[jump[0]]) if len(jump) else float("nan")
    return {
        "knee_elongation": float(e_knee),
        "knee_half_angle": float(np.interp(e_knee, e, a)),
        "initial_stiffness": float(k1),  # lbf per unit elongation
        "final_stiffness": float(k2),
        "stiffness_ratio": float(k2 / k1) if k1 > 0 else float("inf"),
        "stiffening_elongation": e_jump,
        "stiffening_half_angle": float(np.interp(e_jump, e, a)) if len(jump) else float("nan"),
        "final_half_angle": float(a[-1]),
        "final_elongation": float(e[-1]),
    }


def _history_arrays(outcome, theta0: float) -> dict[str, list[float]]:
    rows = outcome.history
    return {
        "elongation": [0.0] + [r["elongation"] for r in rows],
        "force": [0.0] + [r["force"] for r in rows],
        "center_half_angle": [theta0] + [r["center_half_angle"] for r in rows],
        "newton_iterations": [0] + [r["newton_iterations"] for r in rows],
    }


def run_study(
    reduced: bool = False,
    comm: MPI.Comm = MPI.COMM_WORLD,
    mooney_rivlin: MooneyRivlinParameters | None = None,
    progress=None,
) -> dict:
    """Run the three models and measure them (see the module docstring).

    Returns, on every rank, a JSON-ready dict: per model its specimen, counts, status,
    history (elongation, force lbf, centre half angle deg) and its measures (the pinned
    model's jamming; the grids' ε_xx profile metrics at the comparison elongation).
    ``progress(message)`` is called (rank 0) before each run.
    """
    import time

    from ..api import build_case

    sizes = study_sizes(reduced)
    mr = mooney_rivlin or THESIS_TUNED
    out: dict = {"reduced": reduced, "units": "inch, lbf, s, psi; angles in degrees"}

    def say(msg):
        if progress is not None and comm.rank == 0:
            progress(msg)

    # -- rack-edge pinned, Mooney–Rivlin --------------------------------------------------
    say("rack-edge pinned ±50°, Mooney–Rivlin")
    case = build_case("bias-extension", {"loading.max_elongation": sizes.pinned_elongation})
    t0 = time.perf_counter()
    run = UnitCellBiasExtension(case, sizes.pinned, "mooney-rivlin", comm, mr)
    res = run.run()
    hist = _history_arrays(res, sizes.pinned.fiber_angle)
    p = sizes.pinned
    out["rack_edge_pinned"] = {
        "specimen": {"length": p.length, "width": p.width, "nx": p.nx, "ny": p.ny,
                     "cell": p.hx, "fiber_angle": p.fiber_angle, "tow_spacing": p.tow_spacing},
        "law": {"name": "mooney-rivlin", "C10": mr.C10, "C01": mr.C01, "C11": mr.C11,
                "C20": mr.C20, "C30": mr.C30, "thickness": mr.thickness},
        "counts": run.preform.counts(),
        "status": res.status,
        "reason": res.reason,
        "wall_time": time.perf_counter() - t0,
        "history": hist,
        "jamming": (jamming(hist["elongation"], hist["force"], hist["center_half_angle"])
                    if len(hist["elongation"]) >= 6 else None),
    }  # fmt: skip
    release_run(run, comm=comm)

    # -- tongue and groove, checkerboard: the transition medium ----------------------------
    for key, spec in (("tongue_groove", sizes.tongue_groove), ("checkerboard", sizes.checkerboard)):
        say(f"{key.replace('_', ' ')} ±45°, transition medium")
        case = build_case(
            "bias-extension",
            {
                "loading.max_elongation": sizes.compare_elongation,
                "loading.output_levels": [sizes.compare_elongation],
            },
        )
        t0 = time.perf_counter()
        run = UnitCellBiasExtension(case, spec, "transition-medium", comm)
        res = run.run()
        cells = run.eps_xx_cells()
        metrics = None
        if comm.rank == 0 and res.status == "completed":
            metrics = column_metrics(cells, spec.hx, spec.hy, spec.length, spec.width)
        metrics = comm.bcast(metrics, root=0)
        out[key] = {
            "specimen": {"length": spec.length, "width": spec.width, "nx": spec.nx,
                         "ny": spec.ny, "cell": spec.hx, "fiber_angle": spec.fiber_angle},
            "counts": run.preform.counts(),
            "status": res.status,
            "reason": res.reason,
            "wall_time": time.perf_counter() - t0,
            "compare_elongation": sizes.compare_elongation,
            "history": _history_arrays(res, spec.fiber_angle),
            "eps_xx": metrics,
        }  # fmt: skip
        release_run(run, comm=comm)
    return out


def plot_study(result: dict, path) -> None:
    """PNG: the pinned model's force and centre half angle against elongation (knee
    marked), and the ε_xx profiles along y of the two central columns of the tongue and
    groove and of the checkerboard."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5), constrained_layout=True)
    pin = result["rack_edge_pinned"]
    h = pin["history"]
    e = 100 * np.asarray(h["elongation"])
    ax = axes[0]
    ax.semilogy(e[1:], np.asarray(h["force"])[1:], "o-", ms=3, color="C0")
    ax.set_xlabel("elongation (%)")
    ax.set_ylabel("force (lbf)", color="C0")
    ax.set_title("rack-edge pinned ±50°, Mooney–Rivlin")
    ax2 = ax.twinx()
    ax2.plot(e, h["center_half_angle"], "s-", ms=3, color="C3")
    ax2.set_ylabel("centre half fiber angle (deg)", color="C3")
    ax2.axhline(18.0, color="C3", lw=0.8, ls=":", label="thesis: jams at 18°")
    jam = pin.get("jamming")
    if jam:
        ax2.axvline(100 * jam["knee_elongation"], color="k", lw=0.8, ls="--",
                    label=f"knee: {100 * jam['knee_elongation']:.1f} %, "
                          f"{jam['knee_half_angle']:.1f}°")  # fmt: skip
    ax2.legend(loc="upper right", fontsize=8)
    for ax, key, title in (
        (axes[1], "tongue_groove", "tongue and groove"),
        (axes[2], "checkerboard", "checkerboard"),
    ):
        m = result[key]["eps_xx"]
        if m is None:
            ax.set_title(f"{title}: no profile ({result[key]['status']})")
            continue
        cc = m["central_columns"]
        for k, style in enumerate(("o-", "s--")):
            ax.plot(cc["eps_xx"][k], cc["y"], style, ms=3, label=f"column x = {cc['x'][k]:.2f} in")
        ax.set_xlabel(f"ε_xx = ln λx at {100 * result[key]['compare_elongation']:.0f} % elongation")
        ax.set_ylabel("y (in)")
        ax.set_title(
            f"{title}: spread {100 * m['column_spread']:.1f} %, "
            f"alternation {m['column_alternation']:.2f}"
        )
        ax.legend(fontsize=8)
    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
