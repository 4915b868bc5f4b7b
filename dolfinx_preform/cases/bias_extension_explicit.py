"""The bias-extension test run explicitly: the reference for the implicit run (BRIEF §4).

The set-up is the implicit case's, reused as it is: :class:`ExplicitBiasExtension` builds a
:class:`~.bias_extension.BiasExtension` (mesh, coupled system, Dirichlet data: every node
fixed out of plane, the clamps fixed transversely and pulled apart by ±d/2) and takes its
system and its ``measures()`` / ``_valid()``. What changes is the solver: central
differences (:mod:`..solver.explicit`) with the clamp displacement ramped smoothly,
d(t) = elongation_max · L · s(t / T), s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, over the loading time T.

The thesis' experiment pulled at 0.2 in/min (24 min to 30 %); a run at that speed would
take ~10⁹ steps of ~1e-6 s. The loading time is therefore shortened (or, equivalently on
this uniform mesh, the mass scaled; see :mod:`..solver.explicit`) until the run is
quasi-static: the kinetic energy stays below 5 % of the internal work once the first 10 %
of the loading time is past (``max_kinetic_ratio`` in the outcome). By default the
loading time is :func:`quasi_static_loading_time`, 1.5 s at cell 2/3 in and 3 s at cell
1/6 in for the thesis specimen (measured: K / W_int at most 4.7 % at cell 2/3): 3.7e5
and 2.9e6 steps with the physical (lumped) mass, 7e3 and 3e4 with the selective tow mass
(``selective_mass``), which is the practical choice.

History rows (the implicit ``HISTORY_COLUMNS``, ``newton_iterations`` = 0 and ``attempts``
= 1, ``step`` the time-step count, plus ``time`` (s), ``kinetic_energy``,
``internal_energy``, ``external_work`` and ``damping_energy`` (lbf·in)) are written at the
case's output levels, at ``loading.max_elongation`` and every ``row_interval`` of
elongation (0.5 % by default); the time step is shortened to land on each. ``force`` is
the internal force at the clamp x = L (as in the implicit run: the inertia of the clamp
nodes is not in it).

With ``model.formulation = "sliding"`` the unknowns are the sliding system's
[membrane | tows] and the mass, the stable step (with the tie's) and the default target
step come from :mod:`..solver.explicit_sliding` (:func:`~..solver.explicit_sliding.sliding_setup`);
the rest (ramp, rows, checks, energies, restart) is the same.

Every ``check_every`` steps (a multiple of ``commit_every``, so the medium's history is
committed there) the state is checked: non-finite values stop the run with status
``failed``; a quad turned non-convex, or a quadrature point below
``solver.min_qp_jacobian``, stops it with status ``limit`` and restores the last state that
passed a check (displacement and the medium's history as the integrator held them), which
gets a last row. Rows are checked the same way.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from ..exceptions import InputError
from ..materials.transition_medium import MediumState
from ..solver.explicit import (
    CentralDifference,
    Densities,
    Energies,
    SelectiveMass,
    SmoothRamp,
    StableStep,
    lumped_mass,
    mass_scale,
    stable_time_step,
)
from .bias_extension import HISTORY_COLUMNS, BiasExtension, RunOutcome

__all__ = [
    "AUTO_TARGET",
    "EXPLICIT_HISTORY_COLUMNS",
    "QUASI_STATIC_RATIO",
    "REFERENCE_LOADING_TIME",
    "ExplicitBiasExtension",
    "ExplicitOutcome",
    "quasi_static_loading_time",
]

log = logging.getLogger(__name__)

EXPLICIT_HISTORY_COLUMNS = [
    *HISTORY_COLUMNS,
    "time",
    "kinetic_energy",
    "internal_energy",
    "external_work",
    "damping_energy",
]

#: Loading time (s) of the thesis specimen (16 × 8 in) at cell 2/3 in that keeps the
#: kinetic energy below 5 % of the internal work after the first 10 % of the ramp
#: (measured 4.7 %); see :func:`quasi_static_loading_time`.
REFERENCE_LOADING_TIME = 1.5

#: The quasi-static criterion: kinetic energy below this fraction of the internal work,
#: once the first ``RATIO_START`` of the loading time is past.
QUASI_STATIC_RATIO = 0.05
RATIO_START = 0.1

#: ``"auto"`` target step of the selective (or scaled) mass: this fraction of the
#: membrane's stable step with the physical mass (the benchmarks' choice; the step study
#: in ``benchmarks/explicit_convergence.py`` halves it).
AUTO_TARGET = 0.5


def quasi_static_loading_time(spec) -> float:
    """A loading time (s) for a quasi-static run of a bias specimen: the ratio K / W_int
    early in the quintic ramp is ≈ 806 / (ω₁ T)², ω₁ the lowest in-plane frequency, which
    goes as √(cell) (the tows' mass per area is ρA√2 / h) and as 1 / size (mass ∝ L W,
    stiffness ∝ W / L), so T = 1.5 s · √((2/3 in) / hx) · √(L W / 128 in²)."""
    return (
        REFERENCE_LOADING_TIME
        * math.sqrt((2.0 / 3.0) / spec.hx)
        * math.sqrt(spec.length * spec.width / 128.0)
    )


@dataclass
class ExplicitOutcome(RunOutcome):
    """:class:`~.bias_extension.RunOutcome` plus the explicit run's own numbers.

    ``steps`` counts time steps; ``newton_iterations`` is 0 and ``attempts`` = steps.
    """

    dt: float = 0.0  # s, the nominal step (the last one may be shorter, see min_dt)
    min_dt: float = 0.0  # s, the smallest step taken by the stability control
    loading_time: float = 0.0  # s
    stable: dict = field(default_factory=dict)  # physical and scaled stable steps
    added_mass_ratio: float = 0.0
    selective_factor: float = 1.0  # largest factor on a tow segment's axial-mode mass
    selective_lag: float = 0.0  # largest (1 + 2μ/m) sin² δθ of the selective mass's direction
    max_kinetic_ratio: float = math.nan  # K / W_int after RATIO_START of the loading time
    max_balance_error: float = math.nan  # energy balance, same window
    energies: dict = field(default_factory=dict)  # at the end (lbf·in)
    #: at every check and row: time (s), elongation, kinetic, internal, external, damping
    trace: dict = field(default_factory=dict)

    @property
    def quasi_static(self) -> bool:
        return self.max_kinetic_ratio < QUASI_STATIC_RATIO

    def max_ratio_after(self, *, time: float | None = None, elongation: float | None = None):
        """Largest K / W_int over the trace after a fraction of the loading time or after
        an elongation (fraction of L)."""
        t = np.asarray(self.trace.get("time", []))
        e = np.asarray(self.trace.get("elongation", []))
        k = np.asarray(self.trace.get("kinetic", []))
        w = np.asarray(self.trace.get("internal", []))
        sel = np.ones(len(t), bool)
        if time is not None:
            sel &= t >= time * self.loading_time
        if elongation is not None:
            sel &= e >= elongation
        sel &= w > 0
        return float((k[sel] / w[sel]).max()) if sel.any() else math.nan


@dataclass
class _Snapshot:
    t: float
    steps: int
    u: np.ndarray
    history: MediumState
    energies: Energies


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise InputError(name, f"{value!r} must be an integer >= 1")
    return int(value)


class ExplicitBiasExtension:
    """The bias-extension case, explicit (one :meth:`run` per instance: the medium's
    history is not reset).

    Args:
        case: a validated bias-extension case (``config.load_case``); the run goes to
            ``loading.max_elongation``.
        comm: the communicator.
        loading_time: T (s) of the smooth ramp to ``loading.max_elongation``; by default
            :func:`quasi_static_loading_time`.
        mass_scaling: target time step (s) for mass scaling, ``"auto"`` (``AUTO_TARGET``
            of the membrane's stable step), or None (physical mass).
        selective_mass: target time step (s) for the selective mass on the tows' axial
            relative motion (:class:`~..solver.explicit.SelectiveMass`), ``"auto"``, or
            None. Applied after ``mass_scaling``; the membrane's own step still bounds
            the step.
        damping: mass-proportional damping α (1/s).
        safety: factor on the critical time step, in (0, 1].
        commit_every: commit the medium's history every this many steps.
        refresh_every: first interval (steps) between re-assemblies of the selective mass
            with the tows' current direction; then adapted to the direction's lag (see
            :class:`~..solver.explicit.CentralDifference`; ``selective_lag`` in the
            outcome).
        check_every: check finiteness and validity every this many steps (a multiple of
            ``commit_every``), and re-evaluate the stable step at the current state
            (:meth:`current_step`; the nominal step is kept while it is the smaller).
        row_interval: elongation between history rows (fraction of L).
        densities: fibre and medium densities (:class:`~..solver.explicit.Densities`).
        max_kinetic_ratio: enforce the quasi-static check: the run stops with status
            ``failed`` at the first check, after ``RATIO_START`` of the loading time, where
            K / W_int exceeds it (None: only reported).
    """

    def __init__(
        self,
        case,
        comm: MPI.Comm = MPI.COMM_WORLD,
        *,
        loading_time: float | None = None,
        mass_scaling: float | None = None,
        selective_mass: float | None = None,
        damping: float = 0.0,
        safety: float = 0.9,
        commit_every: int = 10,
        refresh_every: int = 20,
        check_every: int = 50,
        row_interval: float = 0.005,
        densities: Densities | None = None,
        max_kinetic_ratio: float | None = None,
    ):
        commit_every = _positive_int("commit_every", commit_every)
        if max_kinetic_ratio is not None and not (
            isinstance(max_kinetic_ratio, int | float) and 0.0 < max_kinetic_ratio < 1.0
        ):
            raise InputError("max_kinetic_ratio", f"{max_kinetic_ratio!r} must be in (0, 1)")
        self.max_kinetic_ratio = max_kinetic_ratio
        check_every = _positive_int("check_every", check_every)
        if check_every % commit_every:
            raise InputError(
                "check_every",
                f"{check_every} must be a multiple of commit_every = {commit_every}",
            )
        if not (isinstance(row_interval, int | float) and 0.0 < row_interval <= 1.0):
            raise InputError("row_interval", f"{row_interval!r} must be in (0, 1]")
        self.case = case
        self.comm = comm
        self.implicit = BiasExtension(case, comm)
        self.system = self.implicit.system
        self.preform = self.implicit.preform
        self.spec = self.implicit.spec
        self.densities = densities or Densities()
        self.check_every = check_every
        self.row_interval = float(row_interval)
        if loading_time is None:
            loading_time = quasi_static_loading_time(self.spec)
        self.ramp = SmoothRamp(case.loading.max_elongation, loading_time)
        self.safety = safety
        if self.implicit.sliding:  # the sliding tows: their own dofs and mass, the tie
            from ..solver.explicit_sliding import sliding_setup

            setup = sliding_setup(self.system, self.densities, safety, mass_scaling, selective_mass)
            self._stable_time_step, self.physical_step, self.mass, integrator, targets = setup
        else:
            self._stable_time_step, integrator = stable_time_step, CentralDifference
            physical = lumped_mass(self.system, self.densities)
            self.physical_step: StableStep = stable_time_step(
                self.system, physical, self.densities, safety
            )
            mass = physical
            if mass_scaling == "auto":
                mass_scaling = AUTO_TARGET * self.physical_step.membrane
            if selective_mass == "auto":
                selective_mass = AUTO_TARGET * self.physical_step.membrane
            if mass_scaling is not None:
                mass = mass_scale(self.system, mass, mass_scaling, self.densities, safety)
            if selective_mass is not None:
                mass = SelectiveMass(self.system, mass, selective_mass, self.densities, safety)
            self.mass = mass
            targets = [t for t in (mass_scaling, selective_mass) if t is not None]
        self.stable = self._stable_time_step(self.system, self.mass, self.densities, safety)
        self.dt = min([self.stable.dt, *map(float, targets)])
        self.integrator = integrator(
            self.system,
            self.mass,
            self.ramp,
            damping=damping,
            commit_every=commit_every,
            refresh_every=refresh_every,
        )

    # -- helpers ----------------------------------------------------------------------
    def _say(self, msg, *args):
        if self.comm.rank == 0:
            log.info(msg, *args)

    def levels(self) -> list[float]:
        """Elongations of the history rows: output levels, the end, every row_interval."""
        end = self.case.loading.max_elongation
        n = math.floor(end / self.row_interval + 1e-9)
        lv = sorted(
            {*self.case.loading.levels(), *(k * self.row_interval for k in range(1, n + 1))}
        )
        out: list[float] = []
        for x in lv:
            if x <= end + 1e-12 and (not out or x - out[-1] > 1e-9):
                out.append(min(x, end))
        if out[-1] < end - 1e-9:
            out.append(end)
        return out

    def _snapshot(self, energies: Energies | None = None) -> _Snapshot:
        m = self.system.medium
        return _Snapshot(
            t=self.integrator.t,
            steps=self.integrator.steps,
            u=self.integrator.x.array_r.copy(),
            history=m.snapshot(),
            energies=energies or self.integrator.energies(),
        )

    def _restore(self, snap: _Snapshot):
        """Back to a checked state: displacement and the medium's committed history."""
        sys_ = self.system
        self.integrator.x.array[:] = snap.u
        if self.implicit.sliding:  # [membrane | tows]
            sys_.store(self.integrator.x)
        else:
            self.integrator.x.copy(sys_.u.x.petsc_vec)
            sys_.u.x.scatter_forward()
        sys_.medium.restore(snap.history)

    def _row(self, t: float, steps: int, energies: Energies, wall: float) -> dict:
        lam = self.ramp(t)[0]
        m = self.implicit.measures()
        return {
            "step": steps,
            "elongation": lam,
            "displacement": lam * self.spec.length,
            "force": m["force"],
            "center_half_angle": m["center_half_angle"],
            "newton_iterations": 0,
            "min_jacobian": m["min_jacobian"],
            "min_qp_jacobian": m["min_qp_jacobian"],
            "max_sliding": m["max_sliding"],
            "max_stage": m["max_stage"],
            "attempts": 1,
            "wall_time": wall,
            "time": t,
            "kinetic_energy": energies.kinetic,
            "internal_energy": energies.internal,
            "external_work": energies.external,
            "damping_energy": energies.damping,
        }

    # -- the time loop ----------------------------------------------------------------
    def current_step(self) -> float:
        """The nominal step, lowered if the membrane's step at the current state
        (compressed quads stiffen, :func:`~..solver.explicit.compression_factor`) is
        shorter. Collective."""
        now = self._stable_time_step(
            self.system, self.mass, self.densities, self.safety, current=True
        )
        return min(self.dt, now.dt)

    def run(self, on_step=None, on_energy=None, *, resume=None, checkpoint=None) -> ExplicitOutcome:
        """Integrate to the end of the ramp; ``on_step(row, is_output_level)`` is called
        after each history row, ``on_energy(record)`` at every check and row with the
        energies (``time`` s, ``elongation``, ``kinetic``, ``internal``,
        ``external_work``, ``damping`` lbf·in, ``kinetic_ratio``). Returns the outcome
        (collective).

        ``checkpoint(self, state)`` is called after each row's ``on_step`` with the loop
        state (:class:`~.explicit_restart.ExplicitLoopState`); ``resume`` is such a state
        from :func:`~.explicit_restart.restore_explicit` (the integrator and the medium
        already restored) to go on from."""
        integ = self.integrator
        T = self.ramp.duration
        levels = self.levels()
        milestones = set(self.case.loading.levels())
        times = [self.ramp.time_at(x) for x in levels]
        times[-1] = T
        if resume is None:
            integ.start(0.0)
        t0 = time.perf_counter()
        history: list[dict] = []
        trace: dict[str, list[float]] = {
            k: [] for k in ("time", "elongation", "kinetic", "internal", "external", "damping")
        }
        status, reason = "completed", f"reached elongation {self.ramp.end:g}"
        snap = self._snapshot()
        max_ratio, max_balance = 0.0, 0.0
        dt = self.dt
        min_dt = dt
        k_out = 0
        if resume is not None:  # go on from a checkpoint (taken at a checked row)
            history, trace = list(resume.history), resume.trace
            max_ratio, max_balance = resume.max_ratio, resume.max_balance
            dt, min_dt, k_out = resume.dt, resume.min_dt, resume.k_out
            t0 -= resume.wall_time
        self._say(
            "explicit bias extension: dt %.4g s (stable %.4g s, %s), loading time %.4g s, "
            "%d steps or more, added mass %.3g",
            self.dt, self.stable.critical, self.stable.controlling, T, math.ceil(T / self.dt),
            self.mass.added_ratio,
        )  # fmt: skip

        def track(e: Energies):
            nonlocal max_ratio, max_balance
            for key, val in (
                ("time", integ.t),
                ("elongation", self.ramp(integ.t)[0]),
                ("kinetic", e.kinetic),
                ("internal", e.internal),
                ("external", e.external),
                ("damping", e.damping),
            ):
                trace[key].append(val)
            if integ.t >= RATIO_START * T:
                max_ratio = max(max_ratio, e.kinetic_ratio)
                max_balance = max(max_balance, e.balance_error)
            if on_energy is not None:
                on_energy(
                    {
                        "time": integ.t,
                        "elongation": trace["elongation"][-1],
                        "kinetic": e.kinetic,
                        "internal": e.internal,
                        "external_work": e.external,
                        "damping": e.damping,
                        "kinetic_ratio": e.kinetic_ratio,
                    }
                )

        while k_out < len(times):
            t_out = times[k_out]
            remaining = t_out - integ.t
            landing = remaining <= dt * (1.0 + 1e-9)
            integ.step(remaining if landing else dt)
            if landing:
                integ.t = t_out  # exactly (t + (t_out − t) may differ in the last bit)
            checking = integ.steps % self.check_every == 0
            if checking or landing:
                if not integ.finite():
                    status = "failed"
                    reason = f"non-finite values at t = {integ.t:.6g} s (step {integ.steps})"
                    break
                e = integ.energies()
                track(e)
                ok, why, _ = self.implicit._valid()
                if not ok:
                    status = "limit"
                    reason = (
                        f"kinematic limit of the discrete model at elongation "
                        f"{self.ramp(snap.t)[0]:.5g}: {why} at elongation "
                        f"{self.ramp(integ.t)[0]:.5g}"
                    )
                    break
                snap = self._snapshot(e)
                limit = self.max_kinetic_ratio
                if limit is not None and integ.t >= RATIO_START * T and e.kinetic_ratio > limit:
                    status = "failed"
                    reason = (
                        f"not quasi-static: kinetic energy {e.kinetic_ratio:.3g} of the "
                        f"internal work at elongation {self.ramp(integ.t)[0]:.5g} "
                        f"(t = {integ.t:.6g} s), above {limit:g}: lengthen the loading time"
                    )
                    break
                if checking:
                    dt = self.current_step()
                    min_dt = min(min_dt, dt)
                if landing:
                    row = self._row(integ.t, integ.steps, e, time.perf_counter() - t0)
                    history.append(row)
                    self._say(
                        "t %.4g s (step %d): elongation %.4f, force %.4g lbf, centre half "
                        "angle %.2f deg, K/W_int %.3g",
                        integ.t, integ.steps, row["elongation"], row["force"],
                        row["center_half_angle"], e.kinetic_ratio,
                    )  # fmt: skip
                    if on_step is not None:
                        on_step(row, any(abs(row["elongation"] - x) < 1e-9 for x in milestones))
                    k_out += 1
                    if checkpoint is not None:
                        from .explicit_restart import ExplicitLoopState

                        state = ExplicitLoopState(
                            step=integ.steps,
                            k_out=k_out,
                            dt=dt,
                            min_dt=min_dt,
                            max_ratio=max_ratio,
                            max_balance=max_balance,
                            wall_time=row["wall_time"],
                            history=history,
                            trace=trace,
                        )
                        checkpoint(self, state)
        final = self.ramp(integ.t)[0]
        if status == "limit":
            self._restore(snap)
            final = self.ramp(snap.t)[0]
            if not history or history[-1]["time"] < snap.t:
                row = self._row(snap.t, snap.steps, snap.energies, time.perf_counter() - t0)
                history.append(row)
                if on_step is not None:
                    on_step(row, False)
        elif status == "failed":
            final = self.ramp(snap.t)[0]
        end_e = snap.energies if status != "completed" else integ.energies()
        wall = time.perf_counter() - t0
        self._say("%s: %s (%d steps, %.1f s)", status, reason, integ.steps, wall)
        return ExplicitOutcome(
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
            loading_time=T,
            stable={"physical": self.physical_step.as_dict(), "used": self.stable.as_dict()},
            added_mass_ratio=self.mass.added_ratio,
            selective_factor=getattr(self.mass, "relative_factor", 1.0),
            selective_lag=getattr(self.mass, "lag", 0.0),
            max_kinetic_ratio=max_ratio,
            max_balance_error=max_balance,
            energies={
                "kinetic": end_e.kinetic,
                "internal": end_e.internal,
                "external": end_e.external,
                "damping": end_e.damping,
                "balance_error": end_e.balance_error,
            },
            trace=trace,
        )
