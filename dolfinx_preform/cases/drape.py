"""The thesis' hemisphere draping run (§3.5–3.6; BRIEF §4), run implicitly.

Set-up: an 8 × 8 in ±45° checkerboard blank (cell 1/6 in: 2304 shells + 2304 trusses)
between two zero-gap holder plates 10 × 10 in with a 6 × 6 in opening (inner edge
rounded, ``tools.holder_edge_radius``), free to slide between them (only the vertical
motion is held, frictionless unless ``tools.friction`` > 0; ``tools.holder_pressure`` p
presses the plates onto the blank instead, each plate's face p / k into its mid-surface
for the penalty k); a rigid sphere of radius
2 in rises from below, tangent to the blank at the start, to ``loading.max_penetration``
(thesis: 2.5 in).

How the implicit drape gets through (what the trials of issue 4 lacked):

* **Tows that go slack.** Dry tows buckle under any compression; with the full EA in
  compression the net jams (measured: Newton stalls at 0.23 in). ``tows.compression_ratio``
  r (default 0) keeps r·EA in compression, and the switch is a C¹ ramp over
  ``tows.slack_strain`` δ (:meth:`~..materials.tow.TowLaw._law`): a jump in stiffness
  makes Newton cycle between slack and taut (measured: stall at 0.34 in).
* **Inertia as the regulariser.** A flat, unstressed net has no out-of-plane stiffness;
  backward-Euler inertia with the preform's own lumped mass (S-2 glass,
  :func:`~..solver.explicit.lumped_mass`) and the punch moving at ``loading.punch_speed``
  makes every step's Jacobian regular. Backward Euler dissipates ½ Δvᵀ M Δv per step; the
  history reports the kinetic and the dissipated energy against the punch work, so the
  quasi-static check (both below 5 % of the work) is on record.
* **A first-step predictor**: the blank inside the opening lifted as a pyramid
  w = d (1 − s/a) (s the plan distance to the centre's square, a the half opening);
  afterwards (``solver.predictor = "velocity"``, the default) every node moved on with
  its backward-Euler velocity, u_n + Δt v_n. A retry after a rejected attempt starts from
  u_n, and a predicted attempt that failed rests the predictor for
  :data:`PREDICTOR_REST` accepted steps (after the edge's slip the velocity is no guide).
  ``"none"`` starts every step from u_n.
* **Exact symmetry constraints.** The rigid in-plane motions are free with a
  frictionless holder. The centre node cannot move in plane (180° rotation symmetry) and
  a node on the diagonal through it moves along the diagonal (mirror symmetry): a
  Dirichlet condition and a stiff point spring on u_x − u_y. Both hold for the symmetric
  solution, so they do not change it. By default an implicit run on a square ±45° blank
  also holds the whole blank to the two diagonal mirrors (``solver.impose_symmetry``,
  below; since session 17): on the thesis mesh the frictionless holder's run fails at
  0.363 in without it and reaches the edge's entry into the opening at 1.757 in with it
  (docs/drape.md, "The thesis case as given"). The figures below were measured before then:
  free runs, unless they say the symmetry was imposed ("tied").

**The holder's margin.** A frictionless holder lets the punch draw the blank in, and
the set-up has little to spare. At 2.5 in the sphere's centre is 0.5 in above the plates;
along a blank axis the meridian path from the pole over the punch (its tangent point
50.6° from the pole, arc 1.77 in) and down the tangent to the opening's edge (2.29 in)
is 4.06 in long against 3 in flat, and the blank overlaps the plates by only 1 in there.
Along a diagonal the path is 4.98 in against 4.24 in, with 1.41 in of overlap (the tows
run along the diagonals, so this is where they must draw in). The axes have 1.06 in to
find from draw-in and from extension by scissoring. Measured at cell 1/2 in: the edge
midpoints are drawn 0.53 in at 1.79 in and pass the plates' inner edge at 2.104 in, in a
dynamic slip: the kinetic energy is 12 % of the punch work there, and a third of it at
2.108 in, where Newton failed when the run went on.
:meth:`Drape.holder_margin` measures how far the blank's edge still is from the opening,
and a step that takes it inside ends the run with status ``limit`` (with
``loading.stop_at_opening`` = false the run goes on: the edge then hangs free in the
opening; ``holder_margin`` is in the history). Before this check the run went on until
Newton failed. With the thesis shells' bending stiffness
(``medium.bending_stiffness`` = 3.4e-6 lbf·in) the edge passes it at 2.129 in (drawn in
0.94 in), with friction 0.3 on the zero-gap plates at 2.383 in (0.89 in), and with a
holder pressure of 0.002 psi as well at 1.898 in (0.91 in, the symmetry broken by 15 %);
with 0.02 psi and friction 0.3 the run reaches 2.5 in (edge drawn in 0.75 in, 0.12 in
left on the plates), but the diagonal mirror and the 180° rotation break by 6.8 %
(``benchmarks/drape.py``, cell 1/2 in; the last one ``pytest -m slow``).
Where the holder holds the blank, the draw-in is kinematic: the corners at the ends of
the diagonal tows come in as far as an inextensible tow over the punch and the plates'
rounded edge needs (:func:`~..post.theory.diagonal_tow_drawin`: 0.727 in at 2.5 in,
measured 0.724 in; 0.202 against 0.205 in at 1.31 in on the thesis mesh).

**The symmetry and the holder's friction.** The bifurcation of the clamped run is
started by the friction under the plates (measured at cell 1/2 in, holder pressure
0.02 psi, slack tows): with friction 0.3 on the plates only, the diagonal mirror's error
grows from 3e-11 at 0.97 in to 5 % at 1.53 in and ends at 7 %; with friction on the
punch only it stays below 1e-10 (but the edge reaches the opening at 2.136 in); with no
friction it stays at 4e-16 to 1.5 in. Tows that keep their EA in compression
(``tows.compression_ratio`` = 1, as the thesis' LS-DYNA trusses) hold the symmetry: the
same clamped run reaches 2.5 in symmetric to 4.2e-7, with bursts to 8e-5 during the
snaps at 2.28–2.41 in that decay again (166 steps, 3114 Newton iterations, 49 s). At
cell 1/4 in the same set-up breaks the diagonal mirror from 0.85 in on (6 % at 1.5 in),
and on the thesis mesh the run wrinkles, breaks the symmetry by 3–8 % and lets the edge
into the opening at 2.28 in (0.02 psi) and 2.37 in (0.05 psi). Going on past it
(``loading.stop_at_opening`` = false) the 0.05 psi run reaches 2.5 in, 17 % off the
symmetry; tied to the symmetric branch (``solver.impose_symmetry``) it reaches 2.5 in
exactly symmetric, with 3.2 % more punch work. Both wrinkle in the free flank (radial
ridges about 0.86 in apart, 0.05–0.06 in high at 2.25 in; indicator 47–58°), and
fold at the edge midpoints once the edge is in the opening.

**Friction and the load step.** The tools' Coulomb friction is regularised on the slip
rate (``tools.slip_rate_regularisation`` v_ε, in/s, :class:`~..solver.nodal.PenaltyContact`),
so the answer converges as the load steps shrink: measured on the clamped run at cell
1/2 in (0.05 psi, friction 0.3, tows in compression, tied), the punch force at 1.0 in is
0.14551–0.14564 lbf for ``loading.max_step`` from 0.1 to 0.0025 in, and spreads by 4.2 %
at 0.25 in, 1.4 % at 0.5 in (``benchmarks/friction_steps.py``). Until session 8 it was
regularised on the step's slip with a fixed length (1e-3 in), and a sliding node's
friction fell as its slip per step fell below that: the same runs gave 0.145 down to
0.071 lbf at 1.0 in. Every friction figure of this docstring and of docs/drape.md measured
before then (the paragraphs above) comes from that law, at the steps those runs took.
The default v_ε = 0.02 in/s (2 % of the punch speed) is the smallest of 0.001, 0.01,
0.02, 0.03, 0.05 in/s with which that run gets past the edge's slip at 2.1 in; slower
slips are viscous, which lowers the force at 1.0 in by 0.8 % against v_ε = 0.001 in/s
(0.0083 against 0.0112 lbf at 0.25 in, where the blank barely slides yet).
Re-measured with it (``pytest -m slow``, cell 1/2 in, 0.02 psi): with slack tows the
run reaches 2.5 in with the diagonal mirror off by 3.6 % (6.8 % before) and the edge
drawn in 0.74 in; with tows in compression it reaches 2.5 in symmetric to 1e-14 (4.2e-7
before). At cell 1/4 in, 0.05 psi, tied, the edge stays on the plates to 2.5 in (0.12 in
left). On the thesis mesh (0.05 psi, tied, going on past the opening) the run reaches
2.5 in exactly symmetric, with the punch force at 2.25 in 0.394 lbf (0.151 before), the
edge into the opening at 2.44 in, and the flank still wrinkled (indicator 37.6°, crests
1.03 in apart and 0.045 in high at 2.25 in); free, it fails at 2.439 in, 4.5 % off the
diagonal mirror (docs/drape.md has the table).

**Stick-slip friction** (session 9, ``tools.friction_law = "stick_slip"``, the default):
the slip-rate law has no memory, so a node held below μ N creeps, and its stick stiffness
μ N / (v_ε Δt) grows as the steps shrink. The friction is now a return mapping with the
elastic slip (up to ``tools.stick_length`` = 1e-3 in) carried from step to step
(:class:`~..solver.nodal.PenaltyContact`, :meth:`~..solver.nodal.PenaltyContact.commit`
after each converged step; in the checkpoints). On the clamped run at cell 1/2 in (to
1.5 in, max_step 0.1 to 0.0025 in) the force spreads by 2.3 % at 0.25 in and 0.014 % at
1.0 in (4.2 % and 0.09 % with the slip rate), the force at 0.25 in is 0.0102–0.0105 lbf
(0.0083–0.0087), and the runs take 136–1666 Newton iterations against 273–4449. To
2.5 in it needs 1469 Jacobians against 1882. The free cell 1/2 in runs at 0.02 psi
change branch: slack tows now stay symmetric to 1.4e-6 (3.6 % off before), tows in
compression end 7.5 % off (symmetric to 1e-14 before).

**Following the symmetric branch.** ``solver.impose_symmetry`` holds every node pair
the two diagonal mirrors swap to u(g X) = g u(X), so the run keeps the exact symmetries
where the free one bifurcates; whether that branch is the one a real blank takes is
then a separate question (docs/drape.md compares the two). By default
(``solver.symmetry_method = "eliminate"``) Newton solves for the symmetric displacements
only, u = S ũ (:class:`~..solver.reduction.Reduction`: a quarter of the unknowns, with
the centre's in-plane dofs and the diagonal node's u_x = u_y built in), on the
Jacobian Sᵀ J S, factorised by sequential MUMPS on every rank
(:data:`~..solver.newton.REDUCED_MUMPS`); Newton's residual and Jacobian then assemble
the shells, hinges and tows of a quarter of the blank only, each counted as often as
the symmetries repeat it (``solver.fundamental_domain``,
:class:`~..solver.fundamental.FundamentalDomain`: the same Sᵀ F and Sᵀ J S to the
rounding). ``"penalty"`` ties the pairs instead, with
the diagonal spring's stiffness (:class:`~..solver.nodal.PairPenalty`) on the full
system: the same answer (to 1e-13 at cell 1/2 in until the step paths part), but the
ties couple each node to its images across the blank, and on the thesis mesh a
Newton iteration costs 285 ms against 98 ms eliminated, serially (181 against 53 ms at
two ranks; ``benchmarks/symmetry_methods.py``, results in
``benchmarks/results/symmetry_methods.json``).

Contact is nodal penalty (:mod:`..solver.nodal`); the penalty rule is documented at
:func:`penalty_stiffness`. Each converged step appends one row to ``history.csv``
(:data:`HISTORY_COLUMNS`). Units: in, lbf, s, psi, lbf·in, degrees.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from mpi4py import MPI

from .. import compat, tags
from ..materials.bending import HingeBending
from ..materials.transition_medium import TransitionMedium
from ..post.measures import cell_node_positions, corner_jacobians
from ..solver.explicit import lumped_mass
from ..solver.fundamental import FundamentalDomain
from ..solver.newton import NewtonSolver
from ..solver.nodal import (
    BackwardEulerInertia,
    NodalSpace,
    PairPenalty,
    PenaltyContact,
    PointSpring,
)
from ..solver.reduction import Reduction
from ..solver.stepping import StepControl
from ..solver.system import CoupledSystem, Dirichlet
from ..tools import HolderPlate, Sphere
from .bias_extension import (
    RunOutcome,
    build_checkerboard,
    count_rejection,
    newton_options,
    solve_step,
    tow_section,
)

import dolfinx.fem as fem  # isort: skip

__all__ = [
    "EXACT_SYMMETRIES",
    "HISTORY_COLUMNS",
    "SYMMETRIES",
    "Drape",
    "edge_entered_opening_at",
    "penalty_stiffness",
]

log = logging.getLogger(__name__)

HISTORY_COLUMNS = [
    "step",
    "penetration",  # punch travel d (in)
    "punch_force",  # force on the punch along its travel (lbf)
    "pole_half_angle",  # half fiber angle at the crossings round the pole (deg; 45 flat)
    "max_shear_angle",  # largest |90° − angle between the tows| over the crossings (deg)
    "newton_iterations",
    "min_jacobian",  # smallest corner area ratio (convex iff > 0)
    "max_tow_strain",  # largest tow (Green–Lagrange) strain, tension > 0
    "max_tool_penetration",  # deepest penetration of a node into a tool (in)
    "wrinkling",  # wrinkling indicator (deg), see Drape.wrinkling
    "drawin_edge",  # inward draw-in of the edge midpoints (in)
    "drawin_corner_tow",  # of the corners (0, 0), (L, W), which tows end at (in)
    "drawin_corner_free",  # of the corners (L, 0), (0, W), on no tow (in)
    "holder_margin",  # plan distance of the blank's edge from the opening (in; < 0 inside)
    "punch_work",  # ∫ punch_force dd (lbf·in)
    "kinetic_energy",  # lbf·in
    "dissipated_energy",  # backward Euler's ½ Δvᵀ M Δv, summed (lbf·in)
    "attempts",
    "wall_time",
]
#: the columns :meth:`Drape.measures` gives, in order (also the explicit drape's)
MEASURED = HISTORY_COLUMNS[6:14]

#: Accepted steps without the velocity predictor after a predicted attempt failed
#: (``solver.predictor``).
PREDICTOR_REST = 5

#: The blank's symmetries about the punch axis: the plan image of a point p of the
#: L × W blank, and the map of a displacement. The first three map the checkerboard onto
#: itself (:data:`EXACT_SYMMETRIES`); the x and y mirrors swap the tow families.
SYMMETRIES = {
    "diagonal_mirror": (lambda p, L, W: (p[1], p[0]), ((0, 1, 0), (1, 0, 0), (0, 0, 1))),
    "antidiagonal_mirror": (
        lambda p, L, W: (W - p[1], L - p[0]),
        ((0, -1, 0), (-1, 0, 0), (0, 0, 1)),
    ),
    "rotation_180": (lambda p, L, W: (L - p[0], W - p[1]), ((-1, 0, 0), (0, -1, 0), (0, 0, 1))),
    "x_mirror": (lambda p, L, W: (L - p[0], p[1]), ((-1, 0, 0), (0, 1, 0), (0, 0, 1))),
    "y_mirror": (lambda p, L, W: (p[0], W - p[1]), ((1, 0, 0), (0, -1, 0), (0, 0, 1))),
}
EXACT_SYMMETRIES = ("diagonal_mirror", "antidiagonal_mirror", "rotation_180")


def edge_entered_opening_at(history) -> float | None:
    """The penetration (in) of the first history row whose ``holder_margin`` is ≤ 0
    (None if none; rows written before the column existed count as outside)."""
    return next((r["penetration"] for r in history if r.get("holder_margin", 1.0) <= 0.0), None)


def penalty_stiffness(case) -> float:
    """The contact penalty k (psi/in) when ``tools.penalty`` is 0.

    Rule: k = 10 · E_max · t / h², E_max the stiffest stage modulus of the medium, t its
    thickness and h the cell: the normal stiffness per unit area of a membrane patch of
    one cell with its stiffest in-plane stiffness, ten times over. At the thesis values
    (190 psi, 0.016 in, 1/6 in) k = 1094 psi/in; the trials found 1e3–1e4 ample. The run
    reports the largest penetration (``max_tool_penetration``), which must stay below the
    tow thickness (0.016 in; checked in the summary).
    """
    return case.contact_penalty()


class Drape:
    """The hemisphere drape built from a validated :class:`~..config.DrapeCase`."""

    def __init__(self, case, comm: MPI.Comm = MPI.COMM_WORLD):
        self.case = case
        self.comm = comm
        spec = case.mesh.spec()
        self.spec = spec
        D = case.medium.bending_stiffness
        self.preform = build_checkerboard(spec, comm, ghost_facets=D > 0)
        params = case.medium_parameters()
        tw = case.tows
        self.bending = HingeBending(self.preform.membrane, D) if D > 0 else None
        self.system = CoupledSystem(
            self.preform,
            lambda mesh: TransitionMedium(mesh, params, stage_rule=case.solver.stage_rule),
            tow_section(tw),
            mip=case.solver.mip,
            extra=[self.bending.residual] if self.bending is not None else (),
            tow_compression_ratio=tw.compression_ratio,
            tow_slack_strain=tw.slack_strain,
            lagged_tangent=case.solver.lagged_tangent,
        )
        self._bending_energy = (
            fem.form(self.bending.energy(self.system.u)) if self.bending is not None else None
        )
        sys_ = self.system
        self.nodes = NodalSpace(sys_.Vs)
        self.center = np.array([spec.length / 2, spec.width / 2])
        tl = case.tools
        c = self.center
        self.punch = Sphere(tl.punch_radius, (c[0], c[1], -tl.punch_radius), name="punch")
        self.penalty = penalty_stiffness(case)
        # the clamp: each plate's face p / k into the blank's mid-surface (0: zero gap)
        self.holder_clamp = (
            PenaltyContact.penetration_for(tl.holder_pressure / self.penalty, tl.contact_smoothing)
            if tl.holder_pressure > 0.0
            else 0.0
        )
        self.plates = [
            HolderPlate(
                tl.holder_opening / 2,
                tl.holder_size / 2,
                side=s,
                z0=-s * self.holder_clamp,
                edge_radius=tl.holder_edge_radius,
                center=(c[0], c[1]),
                name="holder",
            )
            for s in (1, -1)
        ]
        self.contact = PenaltyContact(
            self.nodes,
            [self.punch, *self.plates],
            self.penalty,
            friction=tl.friction,
            slip_rate_regularisation=tl.slip_rate_regularisation,
            friction_law=tl.friction_law,
            stick_length=tl.stick_length,
            smoothing=tl.contact_smoothing,
        )
        mass = case.loading.mass_scale * lumped_mass(sys_).function.x.array
        self.inertia = BackwardEulerInertia(self.nodes, mass)
        self._symmetry()
        sys_.nodal_terms = [self.contact, self.inertia]
        if self.reduction is None:  # the reduction holds both exactly
            sys_.nodal_terms.append(self.spring)
        if self.tie is not None:
            sys_.nodal_terms.append(self.tie)
        self.newton = NewtonSolver(
            sys_,
            newton_options(case.solver, reduced=self.reduction is not None),
            stall_iterations=case.solver.stall_iterations,
            reduction=self.reduction,
            step_limiter=self._contact_step_limiter(),
        )
        self._make_measures()

    # -- set-up ---------------------------------------------------------------------------
    def _contact_step_limiter(self):
        """Newton's step limiter for ``solver.contact_step_limit`` (None when 0)."""
        limit = self.case.solver.contact_step_limit
        if limit == 0.0:
            return None
        # on a fundamental domain, its nodes: u and du keep the symmetry
        nodes = None if self.domain is None else self.system.node_weights[0]
        return lambda x, dx: self.contact.step_scale(
            x.array_r, dx.array_r, self._load, limit, nodes
        )

    def _symmetry(self):
        X, c, h = self.nodes.X, self.center, self.spec.hx
        centre = np.flatnonzero(np.linalg.norm(X[:, :2] - c, axis=1) < 1e-9 * h)
        on_diag = np.flatnonzero(np.linalg.norm(X[:, :2] - (c + 2 * h), axis=1) < 1e-9 * h)
        if self.comm.allreduce(len(centre)) != 1 or self.comm.allreduce(len(on_diag)) != 1:
            raise RuntimeError("the blank's centre and the diagonal node must be mesh nodes")
        dofs = np.concatenate([3 * centre, 3 * centre + 1]).astype(np.int32)
        self.system.set_dirichlet([Dirichlet(dofs, np.zeros(len(dofs)), np.zeros(len(dofs)))])
        # u_x = u_y at the diagonal node: k = 1e3 × the tows' EA / h (lbf/in)
        k = 1e3 * self.system.tow.section.EA / h
        self.spring = PointSpring(self.nodes, on_diag, (1.0, -1.0, 0.0), k)
        self.tie = self.reduction = self.domain = None
        if self.case.solver.impose_symmetry:
            pairs, maps = self.symmetry_pairs()
            if self.case.solver.symmetry_method == "penalty":
                self.tie = PairPenalty(self.nodes, pairs, maps, k)
            else:  # "eliminate": Newton on the symmetric subspace, with u = 0 in plane
                # at the centre (the Dirichlet dofs, by global index on every rank)
                r0 = int(self.nodes.global_nodes[0]) if self.nodes.n_owned else 0
                zero = np.concatenate(self.comm.allgather(r0 * 3 + dofs.astype(np.int64)))
                owners = np.empty(0, np.int64)
                if self.case.solver.fundamental_domain:
                    plan = self._symmetry_maps()
                    self.domain = FundamentalDomain(
                        self.preform.membrane,
                        self.preform.tows,
                        plan,
                        quantum=1e-3 * h,
                        # the four quarters between the diagonals: the one the ranks
                        # share the most evenly (serially the first, ranked by x)
                        orders=(None, *plan),
                    )
                    self.system.restrict(self.domain)
                    # each orbit's unknowns on the rank that assembles its node
                    reps = self.system.node_weights[0].astype(np.int64)
                    owners = np.concatenate(self.comm.allgather(r0 + reps))
                self.reduction = Reduction(
                    self.comm,
                    self.comm.allgather(self.nodes.n_owned),
                    pairs,
                    maps,
                    zero,
                    owners=owners,
                )

    def _symmetry_maps(self):
        """The exact symmetries' point maps on (..., 2) arrays of plan coordinates."""
        L, W = self.spec.length, self.spec.width

        def plan_map(f):
            return lambda P: np.stack(f((P[..., 0], P[..., 1]), L, W), axis=-1)

        return [plan_map(SYMMETRIES[name][0]) for name in EXACT_SYMMETRIES]

    def symmetry_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """The node pairs (a, b) (global indices) with X_a = g X_b for the diagonal
        mirrors g (about x = y and x + y = L through the centre of the square blank), and
        the maps M = g of their displacements: u_a = M u_b on the symmetric branch. Each
        pair once (a ≥ b; a = b on the mirror). The same on every rank. Collective."""
        X, _u = self.gathered_nodes()
        pairs, maps = [], []
        for name, img in self._mirror_images(X, EXACT_SYMMETRIES[:2]).items():
            if (img < 0).any():
                raise RuntimeError("the blank's mesh is not symmetric about its diagonals")
            b = np.flatnonzero(img >= np.arange(len(X)))
            pairs.append(np.stack([img[b], b], axis=1))
            maps.append(np.broadcast_to(np.array(SYMMETRIES[name][1], float), (len(b), 3, 3)))
        return np.concatenate(pairs), np.concatenate(maps)

    def _make_measures(self):
        from ..post.fiber_angle import fiber_angle_field

        pm = self.preform
        mesh = pm.membrane
        D0 = fem.functionspace(mesh, ("DG", 0))
        self.angle = fem.Function(D0, name="fiber_angle")
        self._fiber_angle = lambda: fiber_angle_field(pm, self.system.u, out=self.angle)
        n_local = mesh.topology.index_map(2).size_local
        X = mesh.geometry.x[compat.geometry_dofmap(mesh)].mean(axis=1)[:n_local]
        crossing = np.zeros(n_local, bool)
        cr = pm.membrane_cells.find(tags.CROSSING_SHELL)
        crossing[cr[cr < n_local]] = True
        self._crossing = np.flatnonzero(crossing)
        self._diagonal_sign = self._tow_diagonal(X[:n_local][crossing, :2] - self.center)
        if self._profiled():  # the reference net, built here rather than in the load loop
            from ..post.shear_profile import net_shear

            net_shear(self.case.tools.punch_radius, np.zeros((1, 2)))
        r = max(0.25, 1.5 * self.spec.hx)
        self._pole = np.flatnonzero(crossing & (np.abs(X[:, :2] - self.center).max(axis=1) <= r))
        if self.comm.allreduce(len(self._pole)) == 0:
            raise RuntimeError("no crossing round the pole")
        # draw-in points: edge midpoints, tow corners (0,0),(L,W), free corners (L,0),(0,W)
        L, W = self.spec.length, self.spec.width
        groups = {
            "drawin_edge": [(L / 2, 0), (L, W / 2), (L / 2, W), (0, W / 2)],
            "drawin_corner_tow": [(0, 0), (L, W)],
            "drawin_corner_free": [(L, 0), (0, W)],
        }
        Xn = self.nodes.X[:, :2]
        tol = 1e-9 * self.spec.hx
        on_edge = (
            (np.abs(Xn[:, 0]) < tol)
            | (np.abs(Xn[:, 0] - L) < tol)
            | (np.abs(Xn[:, 1]) < tol)
            | (np.abs(Xn[:, 1] - W) < tol)
        )
        half = self.case.tools.holder_opening / 2
        self._edge = np.flatnonzero(on_edge & (np.abs(Xn - self.center).max(axis=1) > half))
        self._drawin = {}
        for key, pts in groups.items():
            sel = [
                i
                for p in pts
                for i in np.flatnonzero(np.linalg.norm(Xn - p, axis=1) < 1e-9 * self.spec.hx)
            ]
            self._drawin[key] = np.array(sel, np.int64)

    # -- measures -------------------------------------------------------------------------
    def _nodal_u(self) -> np.ndarray:
        return self.system.u.x.array[: 3 * self.nodes.n_owned].reshape(-1, 3)

    def wrinkling_field(self) -> np.ndarray:
        """Per owned shell, the largest angle (deg) between its normal and the mean
        normal at one of its nodes; NaN off the free blank, which is the shells none of
        whose nodes touches a tool (gap ≤ 1e-3 h to the punch or a plate) or shares a
        shell with a node that does. Its maximum is the wrinkling indicator.

        A smooth surface of curvature radius ρ gives about (h / 2ρ) · 180/π (2.4° for the
        punch's 2 in at h = 1/6 in; 0 flat); wrinkles at the scale of the mesh (normals
        alternating from shell to shell) give tens of degrees. The ring of shells next to
        a contact is left out because the blank folds there over the tools' edges (the
        plates' inner edge, ``tools.holder_edge_radius`` = 0.1 in, is rounded over less
        than one shell of the thesis mesh): a fold the tool imposes, not a wrinkle.
        """
        mesh = self.preform.membrane
        n_local = mesh.topology.index_map(2).size_local
        _X, x = cell_node_positions(mesh, self.system.u)
        x = x[:n_local]
        nrm = np.cross(x[:, 3] - x[:, 0], x[:, 2] - x[:, 1])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        dofs = self.system.Vs.dofmap.list[:n_local]
        mean = self._node_sum(dofs, nrm)
        mean = mean / np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
        cosang = np.einsum("ckj,cj->ck", mean[dofs], nrm)
        ang = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0))).max(axis=1)
        tol = 1e-3 * self.spec.hx
        # the gaps once per node (a shell's corners are its nodes), not per corner
        nodes, first = np.unique(dofs.ravel(), return_index=True)
        xn = x.reshape(-1, 3)[first]
        near_tool = np.zeros(len(nodes), bool)
        for tool in (self.punch, *self.plates):
            g, _n, _H = tool.gap(xn, self._load)
            near_tool |= g <= tol
        touch = near_tool[np.searchsorted(nodes, dofs)].any(axis=1)
        near = self._node_sum(dofs, np.repeat(touch[:, None], 3, axis=1).astype(float))[:, 0]
        free = ~(near[dofs] > 0.0).any(axis=1)
        return np.where(free, ang, np.nan)

    def wrinkling(self) -> float:
        """The wrinkling indicator (deg): the largest of :meth:`wrinkling_field` (0 if no
        shell is free). Collective."""
        ang = self.wrinkling_field()
        local = float(np.nanmax(ang)) if np.isfinite(ang).any() else 0.0
        return self.comm.allreduce(local, op=MPI.MAX)

    def _node_sum(self, dofs: np.ndarray, per_cell: np.ndarray) -> np.ndarray:
        """Σ over the owned shells at each node (ghosts included, summed over ranks) of
        a 3-vector per shell; (nodes, 3)."""
        acc = fem.Function(self.system.Vs)
        arr = acc.x.array.reshape(-1, 3)
        np.add.at(arr, dofs.ravel(), np.repeat(per_cell, dofs.shape[1], axis=0))
        acc.x.scatter_reverse(_add())
        acc.x.scatter_forward()
        return acc.x.array.reshape(-1, 3)

    def measures(self, min_jacobian: float | None = None) -> dict[str, float]:
        """The history's measures of the current state; ``min_jacobian``, when the
        caller already has the smallest corner area ratio, is not computed again."""
        comm = self.comm
        sys_ = self.system
        u = sys_.u.x.array
        self._fiber_angle()
        a = self.angle.x.array
        s, n = comm.allreduce(float(a[self._pole].sum())), comm.allreduce(len(self._pole))
        shear = np.abs(90.0 - a[self._crossing])
        if min_jacobian is None:
            mesh = self.preform.membrane
            n_local = mesh.topology.index_map(2).size_local
            cj = corner_jacobians(mesh, sys_.u)[:n_local]
            min_jacobian = comm.allreduce(float(cj.min(initial=np.inf)), op=MPI.MIN)
        tow_eps = self._tow_strain()
        un = self._nodal_u()
        out = {
            "punch_force": -float(self.contact.tool_force(u, self._load, self.punch)[2]),
            "pole_half_angle": 0.5 * s / n,
            "max_shear_angle": comm.allreduce(float(shear.max(initial=0.0)), op=MPI.MAX),
            "min_jacobian": min_jacobian,
            "max_tow_strain": comm.allreduce(float(tow_eps.max(initial=-np.inf)), op=MPI.MAX),
            "max_tool_penetration": self.contact.max_penetration(u, self._load),
            "wrinkling": self.wrinkling(),
            "holder_margin": self.holder_margin(),
        }
        for key, sel in self._drawin.items():
            radial = self.nodes.X[sel, :2] - self.center
            radial /= np.linalg.norm(radial, axis=1, keepdims=True)
            inward = -np.einsum("ij,ij->i", un[sel, :2], radial)
            tot = comm.allreduce(float(inward.sum()))
            cnt = comm.allreduce(len(sel))
            out[key] = tot / cnt if cnt else math.nan
        return out

    def bending_energy(self) -> float:
        """The blank's bending energy Π_b (lbf·in; 0 without ``medium.bending_stiffness``),
        summed over ranks."""
        if self._bending_energy is None:
            return 0.0
        return self.comm.allreduce(fem.assemble_scalar(self._bending_energy))

    def holder_margin(self) -> float:
        """How far the blank's edge still is from the holder opening (in): the smallest
        plan distance, in the opening's square norm, of a node on the blank's edge that
        started under the plates to the opening's edge (the plates' inner edge). Negative
        once a piece of the edge has been drawn into the opening: the holder no longer
        holds it there (``limit``, see :meth:`run`). +inf if no edge node starts under the
        plates. Collective."""
        x = self.nodes.X[self._edge, :2] + self._nodal_u()[self._edge, :2]
        half = self.case.tools.holder_opening / 2
        local = float((np.abs(x - self.center).max(axis=1) - half).min(initial=np.inf))
        return self.comm.allreduce(local, op=MPI.MIN)

    def kinematic_corner_drawin(self, penetration: float) -> float:
        """The draw-in (in) an inextensible diagonal tow needs at its corner at this
        punch ``penetration`` (in), for this case's tools
        (:func:`~..post.theory.diagonal_tow_drawin`); compare ``drawin_corner_tow``."""
        from ..post.theory import diagonal_tow_drawin

        tl = self.case.tools
        return diagonal_tow_drawin(
            penetration, tl.punch_radius, tl.holder_opening / 2, tl.holder_edge_radius
        )

    def gathered_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """(X, u) of every node of the blank on every rank (reference positions and
        displacements, in)."""
        X = np.concatenate(self.comm.allgather(self.nodes.X))
        u = np.concatenate(self.comm.allgather(self._nodal_u()))
        return X, u

    def _mirror_images(self, X: np.ndarray, names) -> dict[str, np.ndarray]:
        """For each symmetry in ``names`` (:data:`SYMMETRIES`), the index in ``X`` of the
        node at g X, per node (−1 where there is none)."""
        L, W = self.spec.length, self.spec.width
        key = {tuple(np.round(p[:2], 9)): i for i, p in enumerate(X)}
        return {
            name: np.array(
                [key.get(tuple(np.round(SYMMETRIES[name][0](p, L, W), 9)), -1) for p in X]
            )
            for name in names
        }

    def symmetry_errors(self) -> dict[str, float]:
        """max |u(g X) − g u(X)| / max |u| for the blank's symmetries g about the punch
        axis (:data:`SYMMETRIES`): the two diagonal mirrors and the 180° rotation map the
        checkerboard onto itself (exact); the x and y mirrors swap the tow families onto
        the other node colour (approximate)."""
        X, u = self.gathered_nodes()
        scale = max(np.abs(u).max(), 1e-300)
        out = {}
        for name, img in self._mirror_images(X, SYMMETRIES).items():
            ok = img >= 0
            M = np.array(SYMMETRIES[name][1], float)
            out[name] = float(np.abs(u[img[ok]] - u[ok] @ M.T).max() / scale)
        return out

    def _tow_diagonal(self, xy) -> int | None:
        """The sign of the 45° line through the pole that the crossings lie on (+1:
        x − L/2 = y − W/2, −1: the other), from the crossings' centroids ``xy`` (from the
        pole); +1 where both lines carry crossings, None where neither does. Collective."""
        from ..post.shear_profile import line_direction, line_offset

        tol = 0.25 * self.spec.hx
        counts = [
            self.comm.allreduce(int((line_offset(xy, line_direction("diagonal", k)) < tol).sum()))
            for k in (1, -1)
        ]
        return 1 if counts[0] else (-1 if counts[1] else None)

    def _profiled(self) -> bool:
        """Whether the blank gets shear profiles: tows that cross at 90°, as the net's."""
        return math.isclose(self.spec.fiber_angle, 45.0, rel_tol=0.0, abs_tol=1e-9)

    def line_shear(self, line: str = "axis") -> tuple[np.ndarray, np.ndarray]:
        """The crossings on the punch along a line of the undeformed blank through the
        pole: their undeformed in-plane positions from the pole ((m, 2), in) and shear
        angles (deg); gathered on every rank, sorted by distance from the pole (rounded
        to 1e-12 in), then x, then y. ``line``: ``"axis"``, the blank's x axis, or
        ``"diagonal"``, the 45° line along the tow through the pole (see
        :mod:`~..post.shear_profile`; none on a blank with no crossing on either 45° line),
        or ``"all"``, every crossing on the punch. A crossing counts when all four of its
        shell's nodes touch the punch (gap below 1e-3 of a cell width) and, on a line,
        its centroid lies within 0.51 of a cell width of it. Collective."""
        from ..post.shear_profile import line_direction, line_offset

        direction = line_direction(line, self._diagonal_sign or 1)
        mesh = self.preform.membrane
        n_local = mesh.topology.index_map(2).size_local
        X, x = cell_node_positions(mesh, self.system.u)
        X, x = X[:n_local], x[:n_local]
        Xc = X.mean(axis=1)[:, :2] - self.center
        g, _n, _H = self.punch.gap(x.reshape(-1, 3), self._load)
        on = (g.reshape(-1, 4) < 1e-3 * self.spec.hx).all(axis=1)
        crossing = np.zeros(n_local, bool)
        crossing[self._crossing] = True
        sel = on & crossing
        if direction is not None:
            sel &= line_offset(Xc, direction) <= 0.51 * self.spec.hx
        if line == "diagonal" and self._diagonal_sign is None:
            sel[:] = False
        xy = np.concatenate(self.comm.allgather(Xc[sel])).reshape(-1, 2)
        s = np.concatenate(self.comm.allgather(np.abs(90.0 - self.angle.x.array[:n_local][sel])))
        order = np.lexsort((xy[:, 1], xy[:, 0], np.round(np.linalg.norm(xy, axis=1), 12)))
        return xy[order], s[order]

    def shear_profiles(self) -> dict | None:
        """The shear on the punch along both lines of :mod:`~..post.shear_profile`, and
        at every crossing on it (``"all"``), against the pin-jointed net on a sphere of
        the punch's radius:
        ``{line: {"x", "y", "r", "shear", "pin_jointed", "direction"}}`` (undeformed
        position from the pole and its distance, in; deg; NaN where the net has no
        value; the line's unit direction), the same on every rank; None unless the tows
        cross at 90° (``mesh.fiber_angle`` = 45°), as the net's do. Uses the fiber angle
        of the last :meth:`measures`. Collective."""
        from ..post.shear_profile import LINES, line_direction, net_shear

        if not self._profiled():
            return None
        out = {}
        for line in LINES:
            xy, s = self.line_shear(line)
            out[line] = {
                "x": xy[:, 0],
                "y": xy[:, 1],
                "r": np.linalg.norm(xy, axis=1),
                "shear": s,
                "pin_jointed": net_shear(self.case.tools.punch_radius, xy),
                "direction": line_direction(line, self._diagonal_sign or 1),
            }
        return out

    def _tow_strain(self) -> np.ndarray:
        tow = self.system.tow
        if not hasattr(self, "_eps_fn"):
            self._eps_fn = fem.Function(tow.N_star.function_space)
            pts = compat.interpolation_points(self._eps_fn.function_space)
            self._eps_expr = fem.Expression(tow.eps, pts)
        self._eps_fn.interpolate(self._eps_expr)
        n = self.preform.tows.topology.index_map(1).size_local
        return self._eps_fn.x.array[:n]

    # -- the load loop --------------------------------------------------------------------
    @property
    def _load(self) -> float:
        return self.system._load

    def _predict(self, x, target: float, first: bool, extrapolate: bool = True):
        if not first:
            if extrapolate and self.case.solver.predictor == "velocity":  # u_n + Δt v_n
                dt, v = self.inertia.dt, self.inertia.v_n
                with x.localForm() as xl:
                    xl.array[: v.size] += dt * v.ravel()
            return
        X, c = self.nodes.X, self.center
        a = self.case.tools.holder_opening / 2
        s = np.maximum(np.abs(X[:, 0] - c[0]), np.abs(X[:, 1] - c[1]))
        with x.localForm() as xl:
            xl.array[: 3 * len(X)].reshape(-1, 3)[:, 2] = target * np.maximum(0.0, 1 - s / a)

    def _step_control(self) -> StepControl:
        case = self.case
        ld = case.loading
        return StepControl(
            end=ld.max_penetration,
            initial=ld.initial_step,
            min_step=ld.min_step,
            max_step=ld.max_step,
            growth=case.solver.growth,
            cutback=case.solver.cutback,
            easy_iterations=case.solver.easy_iterations,
            milestones=list(ld.levels()),
            ceiling=case.solver.step_ceiling,
            ceiling_rise=case.solver.step_ceiling_rise,
        )

    def prime_linear_solver(self):
        """Factorise the matrix the first Newton iteration of a fresh run factorises.

        MUMPS analyses the matrix once, at its first factorisation, and the analysis
        (pivot order, scaling) depends on that matrix's values; the later factorisations
        reuse it. A restarted run calls this before its state is restored, so that its
        solves use the analysis of the uninterrupted run and its history matches that
        run's to rounding (measured: 1e-14 relative on the displacements without it;
        1e-10 on the tows' small strains). One Newton iteration from the first step's
        predictor, with the initial state; nothing of it is kept. Collective.
        """
        sys_, ld = self.system, self.case.loading
        ctl = self._step_control()
        x = sys_.create_vector()
        target = ctl.next_target()
        snap = self.inertia.snapshot()
        self.inertia.start_step((target - ctl.load) / ld.punch_speed)
        self.contact.start_step(x.array_r, (target - ctl.load) / ld.punch_speed)
        self._predict(x, target, first=True)
        sys_.apply_bc_values(x, target)
        sys_.tow.start_step()
        sys_.medium.reset_step_stage()
        snes = self.newton.snes
        rtol, atol, stol, max_it = snes.getTolerances()
        snes.setTolerances(max_it=1)
        try:
            self.newton.solve(x)
        finally:  # on the solver's SNES now: a PETSc error in the solve replaces it
            self.newton.snes.setTolerances(rtol=rtol, atol=atol, stol=stol, max_it=max_it)
        self.inertia.restore(snap)
        x.destroy()

    def run(
        self, on_step=None, wall_budget: float | None = None, *, resume=None, checkpoint=None
    ) -> RunOutcome:
        """Run the punch travel; ``on_step(row, fields_due, newton_result)`` after each
        converged step. Returns the outcome (status completed | failed; ``limit`` when
        the blank's edge has been drawn into the holder opening, :meth:`holder_margin`,
        after the converged step that took it there, which is kept; or ``stopped`` when
        ``wall_budget`` seconds of load loop are spent).

        ``checkpoint(run, state, u_n)`` is called after ``on_step`` with the loop state
        (:class:`~.drape_restart.DrapeLoopState`) and the converged vector; ``resume`` is a
        state from :func:`~.drape_restart.restore_drape` to go on from (the vector, the
        medium's history and the inertia state already in place)."""
        case, sys_ = self.case, self.system
        ld = case.loading
        ctl = self._step_control()
        x = sys_.create_vector()
        u_n = x.copy()
        t0 = time.perf_counter()
        step = total_its = attempts_total = attempts = 0
        history: list[dict] = []
        rejections: dict[str, int] = {}
        work = diss = 0.0
        force_n = 0.0
        status, reason = "completed", f"reached penetration {ld.max_penetration:g} in"
        if resume is not None:  # go on from a checkpoint
            resume.vector.copy(u_n)
            ctl.load, ctl.step, ctl.cap = resume.load, resume.increment, resume.step_cap
            step, total_its, attempts_total = resume.step, resume.newton_iterations, resume.attempts
            history = list(resume.history)
            work, diss, force_n = resume.punch_work, resume.dissipated_energy, resume.punch_force
            t0 -= resume.wall_time
        inertia_n = self.inertia.snapshot()
        # accepted steps left before the velocity predictor is used again
        rest = resume.predictor_rest if resume is not None else 0
        while not ctl.done:
            target = ctl.next_target()
            attempts += 1
            attempts_total += 1
            u_n.copy(x)
            self.inertia.restore(inertia_n)
            self.inertia.start_step((target - ctl.load) / ld.punch_speed)
            self.contact.start_step(u_n.array_r, (target - ctl.load) / ld.punch_speed)
            # after a rejected attempt the retry starts from the last state (the step's
            # motion may be what failed); a predicted attempt that failed keeps the
            # predictor off for the next PREDICTOR_REST accepted steps
            predicted = attempts == 1 and rest == 0
            self._predict(x, target, first=step == 0, extrapolate=predicted)
            sys_.apply_bc_values(x, target)
            res, ok, why = solve_step(self.newton, sys_, x, case.solver.stage_passes, self.comm)
            total_its += res.iterations
            if ok:
                sys_.store(x)
                mesh = self.preform.membrane
                n_local = mesh.topology.index_map(2).size_local
                cj = corner_jacobians(mesh, sys_.u)[:n_local]
                min_cj = self.comm.allreduce(float(cj.min(initial=np.inf)), op=MPI.MIN)
                if min_cj <= 0.0:
                    ok, why = False, f"a quad turned non-convex (corner area ratio {min_cj:.3g})"
            if not ok:
                if predicted and case.solver.predictor != "none":
                    rest = PREDICTOR_REST
                count_rejection(rejections, why)
                log.info("step to %.5f in rejected: %s", target, why)
                if not ctl.reject():
                    status = "failed"
                    reason = f"step below loading.min_step at {ctl.load:.5g} in: {why}"
                    break
                continue
            # accepted
            kin, d_diss = self.inertia.finish_step(x.array_r)
            inertia_n = self.inertia.snapshot()
            self.contact.commit(x.array_r, target)
            sys_.medium.commit()
            x.copy(u_n)
            dd = target - ctl.load
            ctl.accept(target, res.iterations)
            rest = max(rest - 1, 0)
            step += 1
            m = self.measures(min_jacobian=min_cj)
            work += 0.5 * (force_n + m["punch_force"]) * dd
            force_n = m["punch_force"]
            diss += d_diss
            row = {
                "step": step,
                "penetration": target,
                **{k: m[k] for k in ("punch_force", "pole_half_angle", "max_shear_angle")},
                "newton_iterations": res.iterations,
                **{k: m[k] for k in MEASURED},
                "punch_work": work,
                "kinetic_energy": kin,
                "dissipated_energy": diss,
                "attempts": attempts,
                "wall_time": time.perf_counter() - t0,
            }
            attempts = 0
            history.append(row)
            log.info(
                "step %d: penetration %.4f in, punch force %.4g lbf, pole half angle %.2f deg, "
                "%d iterations",
                step, target, row["punch_force"], row["pole_half_angle"], res.iterations,
            )  # fmt: skip
            if on_step is not None:
                on_step(row, ctl.is_milestone(target), res)
            if checkpoint is not None:
                from .drape_restart import DrapeLoopState

                state = DrapeLoopState(
                    step=step,
                    load=ctl.load,
                    increment=ctl.step,
                    step_cap=ctl.cap,
                    newton_iterations=total_its,
                    attempts=attempts_total,
                    wall_time=row["wall_time"],
                    punch_work=work,
                    dissipated_energy=diss,
                    punch_force=force_n,
                    predictor_rest=rest,
                    history=history,
                )
                checkpoint(self, state, u_n)
            margin = row["holder_margin"]
            if margin <= 0.0 < (history[-2]["holder_margin"] if len(history) > 1 else 1.0):
                log.info("the blank's edge entered the holder opening at %.5g in", ctl.load)
            if margin <= 0.0 and ld.stop_at_opening:
                status = "limit"
                reason = (
                    f"the blank's edge was drawn {-margin:.3g} in into the holder opening at "
                    f"penetration {ctl.load:.5g} in: the holder no longer holds it there "
                    "(loading.stop_at_opening = false goes on)"
                )
                break
            spent = self.comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
            if wall_budget is not None and spent > wall_budget and not ctl.done:
                status = "stopped"
                reason = f"wall budget {wall_budget:g} s spent at {ctl.load:.5g} in"
                break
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


def _add():
    import dolfinx.la as la

    return la.InsertMode.add
