"""The hemisphere drape run explicitly: the reference for the implicit drape (issue 5).

The set-up is the implicit run's, reused as it is: :class:`ExplicitDrape` builds a
:class:`~.drape.Drape` (blank, coupled system, tools and penalty contact, symmetry
constraints, measures) and changes only the time integration:

* **Equations of motion**: M ü + α M u̇ + f(u) + f_c(u, d) = 0 on the membrane dofs, f the
  internal force of membrane and tows (F_s + Pᵀ F_t), f_c the nodal penalty contact with
  the punch and the holder plates (:class:`~..solver.nodal.PenaltyContact`: the same
  terms, evaluated at the current positions), integrated by central differences
  (:class:`~..solver.explicit.CentralDifference`). No Jacobian.
* **The same mass and punch motion** as the implicit run: M the preform's lumped mass
  (S-2 glass, :func:`~..solver.explicit.lumped_mass`) times ``loading.mass_scale``; the
  punch at ``loading.punch_speed`` v from t = 0, d(t) = v t (the implicit run's backward
  Euler steps Δt = Δd / v), the blank at rest at the start. Both runs therefore solve the
  same dynamic problem; they differ in the time integration only (backward Euler
  dissipates ½ Δvᵀ M Δv a step, central differences nothing).
* **The same symmetry constraints**, held exactly: the centre node fixed in plane (the
  Dirichlet condition of the implicit run), and u_x = u_y at the diagonal node 2h from it
  (the implicit run's stiff point spring, whose stiffness would cut the explicit step a
  hundredfold): its acceleration is projected onto the constraint, which needs equal
  masses in x and y (lumped: yes), so the constraint force does no work.
* **Stable step**: ``explicit.safety`` times the smallest of the tows' and the membrane's
  element steps (:func:`~..solver.explicit.stable_time_step`, with the mass scale) and
  the contact's nodal step 2 √(m_i / (k_i a_i)) (:func:`_contact_step`: k_i counts the
  tools a node touches, two where the holder presses the blank from both sides, and the
  friction's stick), and with ``medium.bending_stiffness`` the hinges' flexural step
  (:func:`_bending_step`, at the flat start); the membrane's and the contact's are
  re-evaluated at every check (compressed quads stiffen, the penetration grows) and the
  step lowered if they are shorter. A kinetic energy above :data:`KINETIC_BOUND` times
  the punch work stops the run as unstable (``failed``).
* **Energies** (lbf·in): punch work W = ∫ F dd (F the punch force, trapezoid over the
  time steps), kinetic K = ½ vᵀ M v, damping D, internal U = elastic + penalty energy
  = W_f + W with W_f the work of f + f_c (the integrator's); the energy balance
  W = U + K + D is the integrator's own (O(dt²)), reported as
  ``max_energy_balance_error``. The quasi-static check K / U below
  ``explicit.max_kinetic_ratio`` after the first 10 % of the travel is reported, and
  enforced (status ``failed``) only with ``explicit.enforce_quasi_static``: at the
  implicit run's mass and speed the drape is dynamic by design (measured on the reduced
  drape, cell 1/2 in to 0.2 in: K / W = 0.48 at the end of the implicit run).

History rows (:data:`~.drape.HISTORY_COLUMNS`; ``step`` the time-step count,
``newton_iterations`` 0, ``dissipated_energy`` the damping energy) are written every
``explicit.row_interval`` of punch travel, at the output levels and at the end (the step
is shortened to land on each); :data:`EXPLICIT_DRAPE_COLUMNS` adds time and energies.
Every ``explicit.check_every`` steps (a multiple of ``commit_every``: the medium's history
is committed there) non-finite values stop the run (``failed``) and so does a quad turned
non-convex (``failed``: a state with a non-convex quad is not a result, as in the
implicit run); the rows so far are kept.

**Friction** (``tools.friction`` > 0) is the implicit run's stick-slip return mapping
(``tools.friction_law = "stick_slip"``; the slip-rate law, regularised over a load step's
time, is refused): the elastic slips are committed with the medium every
``explicit.commit_every`` time steps (:class:`_Integrator`), and the contact's stable
step includes the stick stiffness μ N / s_e at twice the current deepest penetration
(:func:`_contact_step`, re-evaluated at every check). The work the friction dissipates
is part of the integrator's work of f + f_c, so it is booked in the internal energy U.

A restart checkpoint is written every ``output.checkpoint_every`` history rows, and
``--restart`` goes on from the newest one (:mod:`.drape_explicit_restart`).

Units: inch, lbf, s, psi; energies lbf·in; angles in degrees.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from ..exceptions import InputError
from ..post.measures import corner_jacobians
from ..solver.explicit import (
    CentralDifference,
    Densities,
    Energies,
    ExplicitError,
    LumpedMass,
    SelectiveMass,
    lumped_mass,
    stable_time_step,
)
from ..solver.lifetime import release_run
from .bias_extension import RunOutcome
from .drape import HISTORY_COLUMNS, MEASURED, Drape

__all__ = [
    "DRAPE_ENERGY_COLUMNS",
    "EXPLICIT_DRAPE_COLUMNS",
    "RATIO_START",
    "ExplicitDrape",
    "ExplicitDrapeOutcome",
    "combined_step",
    "scaled_lumped_mass",
]

log = logging.getLogger(__name__)

#: The history columns plus the explicit run's time (s) and energies (lbf·in).
EXPLICIT_DRAPE_COLUMNS = [
    *HISTORY_COLUMNS,
    "time",
    "mean_punch_force",  # punch work over the travel since the last row / that travel (lbf)
    "internal_energy",
    "kinetic_ratio",
    "balance_error",
]

#: energy.csv of an explicit drape: time s, penetration in, energies lbf·in, ratios.
DRAPE_ENERGY_COLUMNS = [
    "time",
    "penetration",
    "kinetic",
    "internal",
    "punch_work",
    "damping",
    "kinetic_ratio",  # K / internal (inf while internal <= 0)
    "kinetic_share",  # K / punch work (the implicit run's measure)
]

#: A run stops as unstable once its kinetic energy exceeds this many times the punch
#: work: the blank starts at rest and the holder plates do no work, so K ≤ W but for the
#: O((ω dt)²) ripple of the integer-time ½ vᵀ M v. Measured: a run whose stable step
#: missed the holder's double contact had K = 47 W at 0.0123 in (K = W at 0.01 in).
KINETIC_BOUND = 1.5

#: The quasi-static ratio is checked after this fraction of the punch travel (before it
#: the internal energy is nearly zero and the ratio means nothing).
RATIO_START = 0.1


def scaled_lumped_mass(system, scale: float, densities: Densities | None = None) -> LumpedMass:
    """The preform's lumped mass times ``scale`` (lbf·s²/in per dof), the mass of the
    implicit drape's backward-Euler inertia; ``tow_scale`` carries the factor into the
    tows' stable step."""
    m = lumped_mass(system, densities)
    m.function.x.array[:] *= scale
    return LumpedMass(
        function=m.function,
        tow=m.tow * scale,
        medium=m.medium * scale,
        tow_scale=np.full_like(m.tow_scale, scale),
    )


class _Integrator(CentralDifference):
    """Central differences with the punch at d(t) = v t: the system's load (the tools'
    position) follows the time, set before every force evaluation.

    With ``contact`` carrying friction history (:attr:`~..solver.nodal.PenaltyContact.
    has_history`, the stick-slip return mapping), its elastic slips are committed with the
    medium's history, every ``commit_every`` steps, at the state just reached, and the
    next trial slip is measured from there: a return mapping over ``commit_every`` time
    steps, as the implicit run's is over a load step. The force at the committed state is
    the same before and after the commit (e = e_tr min(1, s_e/|e_tr|) gives the same
    μ N e_tr / max(|e_tr|, s_e)), so the force the next step starts from stays valid."""

    def __init__(self, system, mass, speed: float, contact=None, **kw):
        self._system_ref = system
        self.speed = float(speed)
        self.contact = contact if contact is not None and contact.has_history else None
        super().__init__(system, mass, lambda t: (self.speed * t, self.speed, 0.0), **kw)

    def _prescribed(self, t):
        self._system_ref._load = self.speed * t
        return super()._prescribed(t)

    def step(self, dt: float):
        super().step(dt)
        if self.contact is not None and self.steps % self.commit_every == 0:
            u = self.x.array_r
            self.contact.commit(u, self._system_ref._load)
            self.contact.start_step(u, dt)


class _DiagonalConstraint:
    """The mass operator with the linear constraint c · a = 0 (c = (e_x − e_y) / √2 at the
    diagonal node: u_x = u_y, its velocity and acceleration likewise): a = a₀ − λ g with
    g = M⁻¹ c and λ = (c · a₀) / (c · g), the Lagrange multiplier's exact solution, for a
    diagonal or a selective (Cholesky) mass alike. The constraint force does no work."""

    def __init__(self, op, pairs: np.ndarray, comm):
        self.op = op
        self.comm = comm
        self.free = op.free
        self.c = np.zeros(len(op.free))
        if len(pairs):
            self.c[pairs[:, 0]] = 1.0 / math.sqrt(2.0)
            self.c[pairs[:, 1]] = -1.0 / math.sqrt(2.0)
        self._sel = np.flatnonzero(self.c)
        self._setup()
        if hasattr(op, "refresh"):
            self.refresh = self._refresh

    def _setup(self):
        self.g = self.op.accel(-self.c, 0.0)  # M⁻¹ c (prescribed rows: 0)
        self.cg = self.comm.allreduce(float(self.c[self._sel] @ self.g[self._sel]))
        if not math.isfinite(self.cg):  # a refresh of the selective mass at a blown-up state
            raise ExplicitError("the mass matrix is not finite: the state is not")
        if not self.cg > 0.0:
            raise RuntimeError("the diagonal constraint's dof has no mass")

    def _refresh(self):
        lag = self.op.refresh()
        self._setup()
        return lag

    def _factorise(self):  # a restart: the selective mass re-assembled from its direction
        self.op._factorise()
        self._setup()

    def accel(self, f, ddlam):
        a = self.op.accel(f, ddlam)
        lam = self.comm.allreduce(float(self.c[self._sel] @ a[self._sel])) / self.cg
        if lam != 0.0:
            a -= lam * self.g
        return a

    def times(self, x):
        return self.op.times(x)

    def reaction(self, a, f):
        return self.op.reaction(a, f)

    def destroy(self):
        self.op.destroy()


@dataclass
class ExplicitDrapeOutcome(RunOutcome):
    """:class:`~.bias_extension.RunOutcome` plus the explicit run's own numbers
    (``final_elongation`` is the final penetration, in)."""

    dt: float = 0.0  # s, the nominal step
    min_dt: float = 0.0  # s, the smallest step of the stability control
    duration: float = 0.0  # s, punch travel / punch speed
    stable: dict = field(default_factory=dict)  # element and contact steps (s)
    mass_scale: float = 1.0
    max_kinetic_ratio: float = math.nan  # K / U after RATIO_START of the travel
    max_kinetic_share: float = math.nan  # K / W, same window
    max_balance_error: float = math.nan
    energies: dict = field(default_factory=dict)  # at the end (lbf·in)


def _bending_step(drape: Drape, mass: LumpedMass, safety: float) -> float:
    """safety · 2 / ω_max of the blank's bending (``medium.bending_stiffness``; inf
    without it), s, collective: ω_max² ≤ max_i Σ_j |K_ij| / m_i (Gershgorin on M⁻¹ K, whose
    eigenvalues are those of M^-½ K M^-½) with K the hinge energy's tangent at the
    flat start and m the lumped mass (the selective mass only adds mass, so its
    step is no shorter). Measured on the reduced blank: the bound is 4.9 times the largest
    eigenvalue, and at D = 3.4e-6 lbf·in the step is 400 times the contact's."""
    if drape.bending is None:
        return math.inf
    import dolfinx.fem as fem
    import dolfinx.fem.petsc as fem_petsc
    import ufl

    V = drape.system.Vs
    u = drape.system.u
    form = fem.form(
        ufl.derivative(drape.bending.residual(u, ufl.TestFunction(V)), u, ufl.TrialFunction(V))
    )
    K = fem_petsc.assemble_matrix(form)
    K.assemble()
    indptr, _, vals = K.getValuesCSR()
    n = len(indptr) - 1
    rows = np.bincount(np.repeat(np.arange(n), np.diff(indptr)), np.abs(vals), minlength=n)
    K.destroy()
    m = mass.function.x.array[:n]
    with np.errstate(divide="ignore"):
        w2 = np.where(m > 0, rows / np.where(m > 0, m, 1.0), 0.0)
    local = float(w2.max(initial=0.0))
    w2max = drape.comm.allreduce(local, op=MPI.MAX)
    return safety * 2.0 / math.sqrt(w2max) if w2max > 0 else math.inf


def combined_step(*steps: float) -> float:
    """The stable step of stiffnesses acting together, from each one's own step (s):
    1 / √(Σ 1 / dt_k²). The largest eigenvalue of M⁻¹ (K₁ + K₂) is at most the sum of
    theirs (Weyl, K_k positive semi-definite), and ω_k = 2 safety / dt_k. Taking the
    smallest step alone instead let a drape at cell 1/2 in, its contact and selective
    tow steps both 3.1e-6 s, grow unstable from 0.24 in of travel (measured: kinetic
    energy 6800 times the punch work at 0.39 in; with a step 0.56 times as long it was
    stable to 0.32 in, as far as it was run)."""
    inv = sum(1.0 / dt**2 for dt in steps if math.isfinite(dt))
    return 1.0 / math.sqrt(inv) if inv > 0.0 else math.inf


def _contact_step(drape: Drape, mass: LumpedMass, safety: float, u=None) -> float:
    """safety · 2 √(m_i / (k_i a_i)), smallest over the owned nodes (s; collective): the
    nodal penalty's own oscillator (curvature terms of the tools left out).

    k_i = k · max(1, c) · (1 + μ (1 + g / s_e)) bounds the norm of the node's contact
    tangent at the state ``u`` (the local dof array; None: the blank at rest), with c
    the largest number of tools a node touches there (a blank pressed between the
    holder plates touches both: 2 k a) and, with friction μ, the stick μ N / s_e =
    μ k a g / s_e (s_e ``tools.stick_length``, g twice the deepest penetration, so that
    it may double before the next check; with the rounding δ of
    ``tools.contact_smoothing`` a node touches from g < δ/2 and g is at least δ/2) and the
    coupling μ k a t nᵀ (|t| ≤ 1) of the normal force's growth."""
    n = drape.nodes.n_owned
    m = mass.function.x.array[: 3 * n : 3]
    c = drape.contact
    x = drape.nodes.positions(np.zeros(3 * n) if u is None else u)
    load = drape.system._load
    gaps = np.array([tool.distance(x, load) for tool in c.tools]).reshape(len(c.tools), n)
    # touching: within the penalty's rounding (tools.contact_smoothing δ: force from g < δ/2)
    touch = (gaps < 0.5 * c.smoothing).sum(axis=0).max(initial=0)
    local = np.array([touch, max(-gaps.min(initial=0.0), 0.5 * c.smoothing)], dtype=float)
    both = np.zeros(2)
    drape.comm.Allreduce(local, both, op=MPI.MAX)
    count, deepest = both
    factor = max(1.0, count)
    if c.mu > 0.0:
        factor *= 1.0 + c.mu * (1.0 + 2.0 * deepest / c.s_e)
    ka = factor * drape.penalty * drape.nodes.area
    with np.errstate(divide="ignore"):
        dt = np.where(ka > 0, 2.0 * np.sqrt(m / np.where(ka > 0, ka, 1.0)), np.inf)
    local_dt = float(dt.min()) if dt.size else math.inf
    return safety * drape.comm.allreduce(local_dt, op=MPI.MIN)


class ExplicitDrape:
    """The drape case, explicit (one :meth:`run` per instance).

    Args:
        case: a validated drape case (``config.load_case("drape", ...)``); its
            ``[explicit]`` section gives the settings (``solver.method`` need not be
            ``explicit``: the reference generator and the tests build it from the
            implicit case's keys).
        comm: the communicator.
    """

    def __init__(self, case, comm: MPI.Comm = MPI.COMM_WORLD):
        if case.tools.friction > 0 and case.tools.friction_law != "stick_slip":
            raise InputError(
                "tools.friction_law",
                f"{case.tools.friction_law!r}: the explicit drape's friction is the "
                "return mapping: must be 'stick_slip'",
            )
        if case.solver.impose_symmetry:
            if "impose_symmetry" in case.solver.model_fields_set:
                raise InputError(
                    "solver.impose_symmetry",
                    "true: the explicit drape cannot tie node pairs (its mass matrix is "
                    "diagonal): must be false for the explicit drape",
                )
            # the implicit run's default (a square blank): the explicit drape runs free
            solver = case.solver.model_copy(update={"impose_symmetry": False})
            case = case.model_copy(update={"solver": solver})
        x = case.explicit
        self.case = case
        self.comm = comm
        self.settings = x
        self.drape = Drape(case, comm)
        d = self.drape
        self.system = d.system
        self.preform = d.preform
        self.spec = d.spec
        self.system.nodal_terms = [d.contact]  # internal + contact forces only
        self.lumped = scaled_lumped_mass(self.system, case.loading.mass_scale)
        self.contact_dt = _contact_step(d, self.lumped, x.safety)
        self.bending_dt = _bending_step(d, self.lumped, x.safety)
        self.physical_step = stable_time_step(self.system, self.lumped, safety=x.safety)
        self.mass = self.lumped
        target = None
        if x.mass == "selective":
            # the tows' axial modes slowed down to the membrane's and the contact's step
            target = x.target_step or min(self.physical_step.membrane * x.safety, self.contact_dt)
            self.mass = SelectiveMass(self.system, self.lumped, target, safety=x.safety)
        self.target_step = target
        self.elements = stable_time_step(self.system, self.mass, safety=x.safety)
        self.dt = self._together(self.elements, self.contact_dt)
        self.integrator = _Integrator(
            self.system,
            self.mass,
            case.loading.punch_speed,
            damping=x.damping,
            commit_every=x.commit_every,
            contact=d.contact,
        )
        sel = d.spring.sel
        pairs = np.stack([3 * sel, 3 * sel + 1], axis=1).astype(np.int64).reshape(-1, 2)
        self.integrator.op = _DiagonalConstraint(self.integrator.op, pairs, comm)
        self.duration = case.loading.max_penetration / case.loading.punch_speed

    # -- helpers ----------------------------------------------------------------------
    def _say(self, msg, *args):
        if self.comm.rank == 0:
            log.info(msg, *args)

    def levels(self) -> list[float]:
        """Penetrations (in) of the history rows: every row_interval, the output levels
        and the end."""
        ld = self.case.loading
        end = ld.max_penetration
        step = self.settings.row_interval
        n = math.floor(end / step + 1e-9)
        lv = sorted({*ld.levels(), *(k * step for k in range(1, n + 1))})
        out: list[float] = []
        for v in lv:
            if v <= end + 1e-12 and (not out or v - out[-1] > 1e-9):
                out.append(min(v, end))
        if out[-1] < end - 1e-9:
            out.append(end)
        return out

    def _punch_force_local(self) -> float:
        """This rank's share of the punch force (lbf) at the current state."""
        d = self.drape
        x = d.nodes.positions(self.integrator.x.array_r)
        g, n, _H = d.punch.gap(x, self.system._load)
        phi, _ = d.contact.pressure_gap(g)
        return float((d.penalty * d.nodes.area * phi * n[:, 2]).sum())

    def current_step(self) -> float:
        """The nominal step, lowered if the membrane's or the contact's step at the
        current state (:func:`_contact_step`: the tools a node touches, the friction's
        stick at the current penetration) is shorter (collective)."""
        now = stable_time_step(self.system, self.mass, safety=self.settings.safety, current=True)
        contact = _contact_step(
            self.drape, self.lumped, self.settings.safety, self.integrator.x.array_r
        )
        return min(self.dt, self._together(now, contact))

    def _together(self, elements, contact: float) -> float:
        """The step of the tows, the membrane, the contact and the bending acting
        together (:func:`combined_step`; the tows' with the selective mass if any)."""
        e = elements
        return combined_step(e.safety * e.tow, e.safety * e.membrane, contact, self.bending_dt)

    def _energies(self, work: float) -> dict[str, float]:
        e: Energies = self.integrator.energies()
        internal = e.internal + work
        return {
            "kinetic": e.kinetic,
            "internal": internal,
            "punch_work": work,
            "damping": e.damping,
            "kinetic_ratio": e.kinetic / internal if internal > 0 else math.inf,
            "kinetic_share": e.kinetic / work if work > 0 else math.inf,
            "balance_error": e.balance_error,
        }

    # -- the time loop ----------------------------------------------------------------
    def run(self, on_step=None, on_energy=None, *, resume=None, checkpoint=None):
        """Integrate the punch travel; ``on_step(row, is_output_level)`` after each history
        row, ``on_energy(record)`` (:data:`DRAPE_ENERGY_COLUMNS`) at every check and row.
        Returns the :class:`ExplicitDrapeOutcome`. Collective.

        ``checkpoint(self, state)`` is called after each row's ``on_step`` with the loop
        state (:class:`~.drape_explicit_restart.ExplicitDrapeLoopState`); ``resume`` is
        such a state from :func:`~.drape_explicit_restart.restore_explicit_drape` (the
        integrator, the medium and the punch position already restored) to go on from."""
        integ = self.integrator
        ld = self.case.loading
        v = ld.punch_speed
        levels = self.levels()
        milestones = set(ld.levels())
        x = self.settings
        if resume is None:
            integ.start(0.0)
        t0 = time.perf_counter()
        history: list[dict] = []
        status, reason = "completed", f"reached penetration {ld.max_penetration:g} in"
        dt = self.dt
        min_dt = dt
        max_ratio = max_share = max_balance = 0.0
        work_local = 0.0
        f_prev = self._punch_force_local()
        k_out = 0
        last_e = self._energies(0.0)
        if resume is not None:  # go on from a checkpoint (taken at a row)
            history = list(resume.history)
            dt, min_dt, k_out = resume.dt, resume.min_dt, resume.k_out
            max_ratio, max_share = resume.max_ratio, resume.max_share
            max_balance, work_local = resume.max_balance, resume.work
            last_e = self._energies(self.comm.allreduce(work_local))
            t0 -= resume.wall_time
        self._say(
            "explicit drape: dt %.4g s (elements %.4g s, %s; contact %.4g s; bending %.4g s), "
            "%.4g s of punch travel, %d steps or more, mass scale %g",
            dt, self.elements.dt, self.elements.controlling, self.contact_dt, self.bending_dt,
            self.duration,
            math.ceil(self.duration / dt), ld.mass_scale,
        )  # fmt: skip
        while k_out < len(levels):
            t_out = levels[k_out] / v
            remaining = t_out - integ.t
            landing = remaining <= dt * (1.0 + 1e-9)
            h = remaining if landing else dt
            try:
                integ.step(h)
            except ExplicitError as exc:
                status = "failed"
                reason = f"{exc} at t = {integ.t:.6g} s (step {integ.steps})"
                break
            if landing:
                integ.t = t_out
                self.system._load = v * t_out
            f_now = self._punch_force_local()
            work_local += 0.5 * (f_prev + f_now) * v * h
            f_prev = f_now
            checking = integ.steps % x.check_every == 0
            if not (checking or landing):
                continue
            if not integ.finite():
                status = "failed"
                reason = f"non-finite values at t = {integ.t:.6g} s (step {integ.steps})"
                break
            work = self.comm.allreduce(work_local)
            e = self._energies(work)
            last_e = e
            pen = v * integ.t
            if on_energy is not None:
                on_energy(
                    {"time": integ.t, "penetration": pen}
                    | {k: e[k] for k in DRAPE_ENERGY_COLUMNS[2:]}
                )
            if integ.t >= RATIO_START * self.duration:
                max_ratio = max(max_ratio, e["kinetic_ratio"])
                max_share = max(max_share, e["kinetic_share"])
                max_balance = max(max_balance, e["balance_error"])
            mesh = self.preform.membrane
            n_local = mesh.topology.index_map(2).size_local
            cj = corner_jacobians(mesh, self.system.u)[:n_local]
            min_cj = self.comm.allreduce(float(cj.min(initial=np.inf)), op=MPI.MIN)
            if min_cj <= 0.0:
                status = "failed"
                reason = (
                    f"a quad turned non-convex (corner area ratio {min_cj:.3g}) at "
                    f"penetration {pen:.5g} in"
                )
                break
            if e["kinetic"] > KINETIC_BOUND * max(e["punch_work"], 0.0) and e["kinetic"] > 0.0:
                status = "failed"
                reason = (
                    f"unstable: kinetic energy {e['kinetic']:.3g} lbf·in above the punch work "
                    f"{e['punch_work']:.3g} lbf·in at penetration {pen:.5g} in (only the "
                    "integration can make it: lower explicit.safety)"
                )
                break
            if (
                x.enforce_quasi_static
                and integ.t >= RATIO_START * self.duration
                and e["kinetic_ratio"] > x.max_kinetic_ratio
            ):
                status = "failed"
                reason = (
                    f"not quasi-static: kinetic energy {e['kinetic_ratio']:.3g} of the "
                    f"internal energy at penetration {pen:.5g} in, above "
                    f"{x.max_kinetic_ratio:g}: lower loading.mass_scale or punch_speed"
                )
                break
            if checking:
                dt = self.current_step()
                min_dt = min(min_dt, dt)
            if landing:
                row = self._row(
                    integ, e, min_cj, time.perf_counter() - t0, history[-1] if history else None
                )
                history.append(row)
                self._say(
                    "t %.4g s (step %d): penetration %.4f in, punch force %.4g lbf, pole half "
                    "angle %.2f deg, K/U %.3g",
                    integ.t, integ.steps, row["penetration"], row["punch_force"],
                    row["pole_half_angle"], e["kinetic_ratio"],
                )  # fmt: skip
                if on_step is not None:
                    on_step(row, any(abs(row["penetration"] - m) < 1e-9 for m in milestones))
                k_out += 1
                if checkpoint is not None:
                    from .drape_explicit_restart import ExplicitDrapeLoopState

                    state = ExplicitDrapeLoopState(
                        step=integ.steps,
                        k_out=k_out,
                        dt=dt,
                        min_dt=min_dt,
                        max_ratio=max_ratio,
                        max_share=max_share,
                        max_balance=max_balance,
                        work=work_local,
                        wall_time=row["wall_time"],
                        history=history,
                    )
                    checkpoint(self, state)
        final = history[-1]["penetration"] if history else 0.0
        wall = time.perf_counter() - t0
        self._say("%s: %s (%d steps, %.1f s)", status, reason, integ.steps, wall)
        return ExplicitDrapeOutcome(
            status=status,
            reason=reason,
            final_elongation=final,
            steps=integ.steps,
            newton_iterations=0,
            attempts=integ.steps,
            wall_time=wall,
            history=history,
            dt=self.dt,
            min_dt=min_dt,
            duration=self.duration,
            stable={
                "lumped_elements": self.physical_step.as_dict(),
                "elements": self.elements.as_dict(),
                "selective_target_s": self.target_step,
                "contact_s": self.contact_dt,
                "bending_s": self.bending_dt if math.isfinite(self.bending_dt) else None,
                "dt_s": self.dt,
            },
            mass_scale=ld.mass_scale,
            max_kinetic_ratio=max_ratio,
            max_kinetic_share=max_share,
            max_balance_error=max_balance,
            energies={k: last_e[k] for k in ("kinetic", "internal", "punch_work", "damping")},
        )

    def _row(self, integ, e: dict, min_cj: float, wall: float, prev: dict | None) -> dict:
        m = self.drape.measures(min_jacobian=min_cj)
        d0, w0 = (prev["penetration"], prev["punch_work"]) if prev else (0.0, 0.0)
        dd = self.system._load - d0
        mean = (e["punch_work"] - w0) / dd if dd > 0 else math.nan
        row = {
            "step": integ.steps,
            "penetration": self.system._load,
            **{k: m[k] for k in ("punch_force", "pole_half_angle", "max_shear_angle")},
            "newton_iterations": 0,
            **{k: m[k] for k in MEASURED},
            "punch_work": e["punch_work"],
            "kinetic_energy": e["kinetic"],
            "dissipated_energy": e["damping"],
            "attempts": 1,
            "wall_time": wall,
            "time": integ.t,
            "mean_punch_force": mean,
            "internal_energy": e["internal"],
            "kinetic_ratio": e["kinetic_ratio"],
            "balance_error": e["balance_error"],
        }
        return row

    def summary(self, out: ExplicitDrapeOutcome) -> dict:
        """The explicit run's numbers for ``summary.json``."""
        x = self.settings
        return {
            "mass": x.mass,
            "time_step": out.dt,
            "min_time_step": out.min_dt,
            "time_steps": out.steps,
            "duration": out.duration,
            "mass_scale": out.mass_scale,
            "stable_step": out.stable,
            "quasi_static": {
                "max_kinetic_ratio": out.max_kinetic_ratio,
                "max_kinetic_share_of_punch_work": out.max_kinetic_share,
                "allowed": x.max_kinetic_ratio,
                "enforced": x.enforce_quasi_static,
                "after_travel_fraction": RATIO_START,
                "passed": bool(out.max_kinetic_ratio <= x.max_kinetic_ratio),
            },
            "max_energy_balance_error": out.max_balance_error,
            "energies": out.energies,
            "units": {"time": "s", "energy": "lbf·in", "mass": "lbf·s²/in"},
        }


def run_drape_explicit(case, out, comm=MPI.COMM_WORLD, *, restart: bool = False, on_step=None):
    """Run the drape ``case`` explicitly into ``out`` (as :func:`.drape_runner.run_drape`:
    ``history.csv``, ``summary.json`` with an ``explicit`` section, ``case.toml``,
    ``fields/`` at the output levels, the plots) plus ``energy.csv``
    (:data:`DRAPE_ENERGY_COLUMNS`, at every check and row) and a restart checkpoint every
    ``output.checkpoint_every`` rows (:mod:`.drape_explicit_restart`). With ``restart``
    it goes on from the newest checkpoint in ``out`` (the same case, else one
    :class:`InputError` and nothing written): ``history.csv`` and ``energy.csv`` are reset
    to the checkpoint's rows, the rest of the fields go to
    ``fields/restart-stepNNNNNN/``. Returns ``(outcome, run_dir)``."""
    from pathlib import Path

    import dolfinx.fem as fem

    from ..config import case_to_dict, case_to_toml
    from ..results import (
        HISTORY_FILE,
        HistoryWriter,
        discard_if_empty,
        prepare_run_directory,
    )
    from .drape_explicit_restart import ExplicitDrapeCheckpointer, restore_explicit_drape
    from .drape_runner import add_frame, drape_summary, write_results
    from .explicit_run import ENERGY_FILE

    resume_from = None
    if restart:  # a checkpoint of the same case, or one line and nothing written
        from .restart import check_restart

        resume_from = check_restart(out, case, comm)
    run_dir = prepare_run_directory(out, comm, restart=restart)
    try:
        t_setup = time.perf_counter()
        xrun = ExplicitDrape(case, comm)
        t_setup = time.perf_counter() - t_setup
    except BaseException:
        discard_if_empty(run_dir, run_dir.created, comm)
        raise
    run = xrun.drape
    resume = None
    fields_dir = Path(run_dir) / "fields"
    if resume_from is not None:
        from .restart import reset_history

        resume = restore_explicit_drape(xrun, *resume_from)
        extra = {ENERGY_FILE: (DRAPE_ENERGY_COLUMNS, resume.energy)}
        reset_history(run_dir, HISTORY_COLUMNS, resume.history, comm, extra=extra)
        fields_dir = fields_dir / f"restart-step{resume.step:06d}"
    shear = fem.Function(run.angle.function_space, name="shear_angle")
    frames: list[dict] = list(resume.frames) if resume is not None else []
    energy_rows: list[dict] = list(resume.energy) if resume is not None else []
    out_cfg = case.output
    writer = None
    if out_cfg.fields:
        from ..post.fields import FieldWriter

        writer = FieldWriter(
            comm, fields_dir, [run.system.u], [run.angle, shear], out_cfg.field_format
        )
    checkpointer = ExplicitDrapeCheckpointer(
        run_dir, out_cfg.checkpoint_every, case_to_dict(case), comm, frames, energy_rows
    )
    with (
        HistoryWriter(Path(run_dir) / HISTORY_FILE, HISTORY_COLUMNS, comm) as history,
        HistoryWriter(Path(run_dir) / ENERGY_FILE, DRAPE_ENERGY_COLUMNS, comm) as energy,
    ):
        if comm.rank == 0:
            (Path(run_dir) / "case.toml").write_text(case_to_toml(case))

        def step_done(row, milestone):
            history.append({k: row[k] for k in HISTORY_COLUMNS})
            if milestone:  # fields and pictures at the output levels
                shear.x.array[:] = 90.0 - run.angle.x.array
                shear.x.scatter_forward()
                if writer is not None:
                    writer.write(row["penetration"])
                add_frame(run, shear, row["penetration"], frames)
            if on_step is not None:
                on_step(row, milestone, None)

        def energy_done(record):
            energy.append(record)
            energy_rows.append(record)

        try:
            outcome = xrun.run(
                on_step=step_done, on_energy=energy_done, resume=resume, checkpoint=checkpointer
            )
        finally:
            if writer is not None:
                writer.close()
    summary = drape_summary(run, outcome, t_setup, frames)
    summary.update(
        newton_iterations=0,
        restarted_from_step=resume.step if resume is not None else None,
        explicit=xrun.summary(outcome),
    )
    write_results(run, outcome, frames, run_dir, summary)
    release_run(xrun, run, comm=comm)
    return outcome, run_dir
