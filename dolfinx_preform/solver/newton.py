"""PETSc SNES Newton on a :class:`~.system.CoupledSystem`, behind a thin wrapper.

Defaults (``DEFAULT_OPTIONS``): Newton with a basic (full-step) line search, direct
solve with MUMPS LU on the system without its Dirichlet rows (PCREDISTRIBUTE), absolute
and relative residual tolerances, divergence test off
(the first MIP iterate may raise the residual). A system may bring its own defaults
(``system.newton_defaults``: the sliding-tow system turns the divergence test on). Every
option can be overridden by the caller (``options``) and from the PETSc command line /
environment under the solver's unique prefix (``preform_<n>_``). The converged reason
is always checked, never asserted.

**Stalls** (``stall_iterations`` N > 0, off by default): Newton gives up as soon as its
residual has not fallen below half its best earlier value within the last N iterations
(reason ``STALLED``), instead of running on to the iteration limit. On the drape the
failed steps are 2-cycles, the residual alternating between two values from the 6th–8th
iteration on (the contact's active set switching); measured at cell 1/2 in (tows in
compression, friction 0.3, holder pressure 0.02 psi, 2.5 in): 2119 instead of 3114
iterations with N = 4, the punch-force curve moved by 1.4 % (relative L2), as much as
halving ``loading.max_step`` moves it (1.4 %). The test replaces PETSc's default one
(:meth:`NewtonSolver._converged`, which keeps its absolute, relative, step and
divergence tests); with N = 0 PETSc's own runs.

**A step limiter** (``step_limiter``, off by default): a callable (x, Δx) → α that
SNES's line search consults before each update (its pre-check): the update is scaled by
α, clamped to [:data:`MIN_STEP_SCALE`, 1] and reduced over the ranks (the smallest
wins). x and Δx are always the full system's vectors (with a reduction, S ũ and −S y).
The drape limits how deep an update takes a node into a tool it does not touch yet
(:meth:`~.nodal.PenaltyContact.step_scale`, ``solver.contact_step_limit``).
"""

from __future__ import annotations

import contextlib
import inspect
import itertools
import math
import time
import weakref
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from .. import compat  # noqa: F401
from ..exceptions import InputError

from petsc4py import PETSc  # isort: skip

__all__ = [
    "DEFAULT_OPTIONS",
    "LINEAR_SOLVERS",
    "MIN_STEP_SCALE",
    "REDUCED_MUMPS",
    "NewtonResult",
    "NewtonSolver",
]

DEFAULT_OPTIONS: dict[str, object] = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "basic",
    "snes_rtol": 1e-9,
    "snes_atol": 1e-9,
    "snes_stol": 0.0,
    "snes_max_it": 30,
    "snes_divergence_tolerance": 1e300,  # off (-1 would mean "PETSc default" = 1e4)
    # PCREDISTRIBUTE drops the rows and columns of the Dirichlet dofs (identity rows) and
    # hands the rest to MUMPS LU with its automatic ordering choice; measured on the
    # thesis bias case (benchmarks/bias_extension.py): 68 ms per Newton iteration against
    # 115 ms for plain MUMPS LU on the whole system.
    "ksp_type": "preonly",
    "pc_type": "redistribute",
    "redistribute_ksp_type": "preonly",
    "redistribute_pc_type": "lu",
    "redistribute_pc_factor_mat_solver_type": "mumps",
    "redistribute_mat_mumps_icntl_7": 7,
    # workspace 400 % above MUMPS' estimate (its default: 20 %): on the h/2 bias mesh
    # with sliding tows (112320 unknowns) the factorisation failed with FACTOR_OUTMEMORY
    # (MUMPS INFOG(1) = -9, delayed pivots) at 10 % elongation with 20 %; on the h/4 mesh
    # (445824 unknowns, np=2) the first factorisation failed with 100 % and went through
    # with 400 %, to 25 % at 1.8 GiB per rank (benchmarks/scaling.py; README)
    "redistribute_mat_mumps_icntl_14": 400,
}

#: Linear solver presets (``solver.linear_solver``), merged over ``DEFAULT_OPTIONS``.
#: ``mumps``: the default direct solve above. ``iterative``: conjugate gradients (the
#: tangent is symmetric) preconditioned by block Jacobi with one ICC(1) block per rank,
#: on the whole system, relative tolerance
#: 1e-10 so that Newton keeps its convergence; a linear solve that does not converge in
#: 5000 iterations fails the Newton solve (the step is cut back). This PETSc build has
#: GAMG but not hypre; GMRES/CG + GAMG did not reach 1e-10 in 3000 iterations on the
#: thesis mesh (the tows are 1e5 times stiffer than the membrane), ASM + LU gave NaN at
#: two ranks; ``iterative`` did. Compared with MUMPS in benchmarks/scaling.py.
LINEAR_SOLVERS: dict[str, dict[str, object]] = {
    "mumps": {},
    "iterative": {
        "ksp_type": "cg",
        "ksp_rtol": 1e-10,
        "ksp_atol": 1e-14,
        "ksp_max_it": 5000,
        "pc_type": "bjacobi",
        "sub_pc_type": "icc",
        "sub_pc_factor_levels": 1,
        # None: drop the default's options (no PCREDISTRIBUTE: the Dirichlet rows are
        # identity rows with zero columns, harmless to CG)
        **{k: None for k in DEFAULT_OPTIONS if k.startswith("redistribute_")},
    },
}

#: The MUMPS preset on a reduced system (``reduction``, :mod:`.reduction`): every rank
#: factorises the whole reduced matrix with sequential MUMPS (PCREDUNDANT). Parallel
#: MUMPS on the reduced drape at two ranks was not deterministic: two identical runs in
#: one process (cell 1/2 in, symmetry eliminated) parted at the second factorisation in
#: the last digits, so restarts would not repeat a run. Redundant, they agree to the bit;
#: the reduced system has about a quarter of the unknowns (1825 of 7203 on the thesis
#: mesh).
#:
#: MUMPS' scaling is off (ICNTL(8) = 0; its default, 77, computes one at every
#: factorisation): on the thesis drape's reduced tangent at 2.0 in (1825 unknowns) a
#: factorisation and solve take 2.80 against 3.56 ms, the solve's relative residual
#: 9.6e-10 against 1.1e-9 (benchmarks/reduced_lu.py); the faster thesis command to
#: 2.0 in takes 2146 against 2141 iterations in 20.1 against 22.2 s (docs/drape.md, "Session
#: 20"). The implicit drape's defaults use this preset too (the symmetry eliminated).
REDUCED_MUMPS: dict[str, object] = {
    "pc_type": "redundant",
    "redundant_pc_type": "lu",
    "redundant_pc_factor_mat_solver_type": "mumps",
    "redundant_mat_mumps_icntl_7": 7,
    "redundant_mat_mumps_icntl_8": 0,
    "redundant_mat_mumps_icntl_14": 400,
    **{k: None for k in DEFAULT_OPTIONS if k.startswith("redistribute_")},
}

#: The smallest factor a step limiter may scale a Newton update by (``step_limiter``):
#: an update is never cut to less than a twentieth, so an attempt keeps moving (on the
#: thesis drape the median factor was 0.2, the smallest ones hit this floor).
MIN_STEP_SCALE = 0.05

_counter = itertools.count()


@dataclass
class NewtonResult:
    converged: bool
    reason: str
    iterations: int
    residuals: list[float] = field(default_factory=list)


def _ptap(A: PETSc.Mat, P: PETSc.Mat) -> PETSc.Mat:
    """Pᵀ A P as a product that later calls repeat with ``A.ptap(P, result=C)``. On one
    rank (sequential AIJ) PETSc's ``rap`` algorithm: Pᵀ (A P) as two products. Measured on
    the faster thesis drape's reduced tangent at 1.0 in (7203 × 1825 S): 0.34 against
    0.75 ms for PETSc's default, the same matrix to the bit. Other matrix types, or a
    ``matptap_via`` the user set, keep PETSc's choice."""
    opts = PETSc.Options()
    if A.getType() != PETSc.Mat.Type.SEQAIJ or opts.hasName("matptap_via"):
        return A.ptap(P)
    opts["matptap_via"] = "rap"
    try:
        return A.ptap(P)
    finally:
        opts.delValue("matptap_via")


def _delete_options(keys: list[str]) -> None:
    """Take ``keys`` (full option names) out of PETSc's options database."""
    opts = PETSc.Options()
    for key in keys:
        opts.delValue(key)


def _reason_name(code: int) -> str:
    for name in dir(PETSc.SNES.ConvergedReason):
        if not name.startswith("_") and getattr(PETSc.SNES.ConvergedReason, name) == code:
            return name
    return str(code)


class NewtonSolver:
    """SNES Newton for ``system`` with residual/Jacobian callbacks.

    Args:
        system: provides ``residual(snes, x, F)``, ``jacobian(snes, x, J, P)``, ``F``, ``J``.
        options: PETSc options merged over ``DEFAULT_OPTIONS`` and the system's
            ``newton_defaults`` (keys without prefix); a value ``None`` removes a default
            option.
        prefix: options prefix; a unique ``preform_<n>_`` by default. A prefix given
            must not be another living solver's: a solver's options leave PETSc's
            database with it (:meth:`destroy`, or when it is collected).
        stall_iterations: N > 0 stops a solve whose residual has not fallen below half
            its best earlier value within the last N iterations (reason ``STALLED``);
            0 (default): PETSc's own convergence test.
        reduction: a :class:`~.reduction.Reduction` u = S ũ: Newton then solves
            Sᵀ F(S ũ) = 0 with the Jacobian Sᵀ J S (the system's callbacks assemble F and
            J on the full vector); :meth:`solve` still takes and returns the full x,
            projected onto the subspace. None (default): the full system.
        step_limiter: ``(x, dx) -> α`` on the full vectors (x the iterate, dx the
            Newton update): each update is scaled by α clamped to [MIN_STEP_SCALE, 1]
            (the smallest over the ranks); None (default): full updates.
    """

    def __init__(
        self,
        system,
        options: dict | None = None,
        prefix: str | None = None,
        stall_iterations: int = 0,
        reduction=None,
        step_limiter=None,
    ):
        if int(stall_iterations) != stall_iterations or stall_iterations < 0:
            raise ValueError(f"stall_iterations = {stall_iterations!r}: must be an integer >= 0")
        self.stall_iterations = int(stall_iterations)
        self.system = system
        comm = system.Vs.mesh.comm
        self.prefix = prefix or f"preform_{next(_counter)}_"
        # a system may bring its own defaults (``system.newton_defaults``); the caller's
        # options win over them
        merged = {**DEFAULT_OPTIONS, **getattr(system, "newton_defaults", {}), **(options or {})}
        self.options = {k: v for k, v in merged.items() if v is not None}
        opts = PETSc.Options()
        placed = []  # the keys set here (not those the command line set)
        for k, v in self.options.items():
            key = f"{self.prefix}{k}"
            if not opts.hasName(key):  # the command line wins over the defaults
                opts[key] = v
                placed.append(key)
        self._comm = comm
        self.reduction = reduction
        self._Jr: PETSc.Mat | None = None  # Sᵀ J S, made at the first solve
        self._xr: PETSc.Vec | None = None  # ũ, and the full work vectors
        self._xfull: PETSc.Vec | None = None
        self._Ffull: PETSc.Vec | None = None
        self.step_limiter = step_limiter
        self._x_lim: PETSc.Vec | None = None  # the full x and dx of the step limiter
        self._dx_lim: PETSc.Vec | None = None
        self.scaled_updates = 0  # Newton updates the step limiter scaled down
        self._callback_error: str | None = None
        self._residuals: list[float] = []
        self._stalled = False
        self._fnorms: list[float] = []  # ‖F‖ per iteration, for the stall test
        try:
            self.snes = self._make_snes()
        except PETSc.Error as e:  # an option PETSc cannot take
            _delete_options(placed)
            # PETSc's own last line says what it refused ("Unsupported viewer true")
            said = [ln.split("]", 1)[-1].strip() for ln in str(e).splitlines()[1:]]
            why = f": {said[-1]}" if said and said[-1] else ""
            raise InputError(
                "solver.petsc_options",
                f"PETSc refused the solver's options (PETSc error {e.ierr}{why}); each "
                "must be a PETSc option name without the leading '-' and a value PETSc "
                'accepts for it, e.g. snes_monitor = "ascii"',
            ) from None
        # a solver dropped without destroy() takes its options out of PETSc's database
        # too: left there unread (a solver that never solved), PETSc lists each as an
        # "Option left" warning when the process ends
        self._drop_options = weakref.finalize(
            self, _delete_options, [f"{self.prefix}{k}" for k in self.options]
        )
        self.rebuilds = 0  # SNES objects replaced after a PETSc error (see solve)
        self.solve_time = 0.0  # seconds inside SNES (assembly callbacks included)

    def _make_snes(self) -> PETSc.SNES:
        system = self.system
        snes = PETSc.SNES().create(self._comm)
        snes.setOptionsPrefix(self.prefix)
        if self.reduction is None:
            snes.setFunction(self._guarded(system.residual), system.F.duplicate())
            snes.setJacobian(self._guarded(system.jacobian), system.J)
        else:
            snes.setFunction(self._guarded(self._reduced_residual), self.reduction.create_vector())
            if self._Jr is not None:
                snes.setJacobian(self._guarded(self._reduced_jacobian), self._Jr)
        snes.setFromOptions()
        snes.getKSP().setFromOptions()
        snes.setMonitor(self._guarded(self._monitor))
        if self.step_limiter is not None:
            snes.setLineSearchPreCheck(self._guarded(self._precheck))
        if self.stall_iterations:
            snes.setConvergenceTest(self._guarded(self._converged))
        return snes

    # -- the reduced system (u = S ũ) -------------------------------------------------------
    def _reduced_residual(self, snes, xr, Fr):
        self.reduction.expand(xr, self._xfull)
        self.system.residual(snes, self._xfull, self._Ffull)
        self.reduction.S.multTranspose(self._Ffull, Fr)

    def _reduced_jacobian(self, snes, xr, Jr, Pr):
        self.reduction.expand(xr, self._xfull)
        J = self.system.J
        self.system.jacobian(snes, self._xfull, J, J)
        J.ptap(self.reduction.S, result=Jr)

    def _start_reduced(self, x: PETSc.Vec):
        """The full work vectors and, at the first solve, Sᵀ J S's pattern: the PtAP
        needs an assembled J, so J is assembled once at x (counted with the others)."""
        if self._xfull is None:
            self._xr = self.reduction.create_vector()
            self._xfull = x.duplicate()
            self._Ffull = x.duplicate()
        if self._Jr is None:
            J = self.system.J
            self.system.jacobian(None, x, J, J)
            self._Jr = _ptap(J, self.reduction.S)
            self.snes.setJacobian(self._guarded(self._reduced_jacobian), self._Jr)

    def solve(self, x: PETSc.Vec) -> NewtonResult:
        """Solve F(x) = 0 from the initial guess x (updated in place). With a reduction,
        x is first projected onto its subspace. The system's ``begin_solve()``, if it
        has one, is called first (a lagged tangent part is assembled afresh)."""
        begin = getattr(self.system, "begin_solve", None)
        if begin is not None:
            begin()
        if self.reduction is not None:
            return self._solve_reduced(x)
        return self._solve(x)

    def _solve_reduced(self, x: PETSc.Vec) -> NewtonResult:
        self._start_reduced(x)
        self.reduction.restrict(x, self._xr)
        result = self._solve(self._xr)
        self.reduction.expand(self._xr, x)
        return result

    def _solve(self, x: PETSc.Vec) -> NewtonResult:
        self._residuals = []
        self._callback_error = None
        t0 = time.perf_counter()
        # SNES solves into a work vector: when a PETSc error aborts SNESSolve, the read
        # lock it put on its solution vector is never popped, and that vector can no longer
        # be written (seen as "VecCopy ... locked for read-only access" on the next
        # attempt); the locked work vector is then dropped, the caller's x stays usable.
        work = getattr(self, "_work", None)
        if work is None or work.getSizes() != x.getSizes():
            work = self._work = x.duplicate()
        x.copy(work)
        try:
            self.snes.solve(None, work)
        except PETSc.Error as e:  # e.g. a zero pivot in the factorisation
            self._work = None
            its = self.snes.getIterationNumber()
            why = f"PETSc error {e.ierr}"
            if self._callback_error is not None:  # a Python exception in a callback
                why += f" ({self._callback_error})"
            # the aborted SNESSolve leaves read locks on SNES's own vectors (the function
            # vector, the line search's work vectors): every later solve would fail with
            # PETSc error 73 in VecSet (measured on the thesis-mesh drape at 1.5976 in:
            # every cutback then failed down to min_step). A fresh SNES, same options.
            self._replace_snes()
            return NewtonResult(False, why, its, list(self._residuals))
        finally:
            self.solve_time += time.perf_counter() - t0
        work.copy(x)
        code = self.snes.getConvergedReason()
        res = list(self._residuals)
        ok = code > 0 and all(math.isfinite(r) for r in res)
        if self._stalled:
            return NewtonResult(False, "STALLED", self.snes.getIterationNumber(), res)
        if ok:
            with x.localForm() as xl:
                finite = bool(np.isfinite(xl.array_r).all())
            ok = x.getComm().tompi4py().allreduce(finite, op=MPI.LAND)
        return NewtonResult(ok, _reason_name(code), self.snes.getIterationNumber(), res)

    def _replace_snes(self):
        old = self.snes
        self.snes = self._make_snes()
        self.rebuilds += 1
        with contextlib.suppress(PETSc.Error):
            old.destroy()

    def _precheck(self, x, y):
        """SNES's line-search pre-check: the update is x − y; scale y by the step
        limiter's α (see ``step_limiter``). Returns whether y changed. Collective."""
        if self._dx_lim is None:
            full = self.system.u.x.petsc_vec
            self._dx_lim = full.duplicate()
            if self.reduction is not None:
                self._x_lim = full.duplicate()
        dx = self._dx_lim
        if self.reduction is None:  # x is the full iterate already
            xf = x
            y.copy(dx)
        else:
            xf = self._x_lim
            self.reduction.expand(x, xf)
            self.reduction.expand(y, dx)
        dx.scale(-1.0)
        error = None
        try:
            alpha = float(self.step_limiter(xf, dx))
        except Exception as exc:  # every rank must reach the reduction, or they hang
            error, alpha = exc, -np.inf
        alpha = self._comm.allreduce(alpha, op=MPI.MIN)
        if error is not None:
            raise error
        if alpha == -np.inf:
            raise RuntimeError("the step limiter failed on another rank")
        if not alpha < 1.0:
            return False
        y.scale(max(alpha, MIN_STEP_SCALE))
        self.scaled_updates += 1
        return True

    def _guarded(self, callback):
        """``callback`` for SNES, keeping the message of a Python exception it raises:
        petsc4py turns that into a PETSc error (101 in 3.26, -1 in Debian's 3.22) and
        drops the text.

        The callback is held weakly (a bound method through ``weakref.WeakMethod``), and
        this solver too: SNES keeps its callbacks in C, where Python's garbage collector
        cannot see them, so strong ones made a cycle (solver → SNES → callback → solver)
        that kept every run alive with its meshes, and about 30 MPI communicators a run:
        a study of some 60 runs in one process exhausted MPICH's 2048 (measured; the
        np=2 restart tests came within 30 of it)."""
        owner = weakref.ref(self)
        if inspect.ismethod(callback):
            method = weakref.WeakMethod(callback)
        else:
            method = lambda: callback  # noqa: E731  (a plain function: held as it is)

        def call(*args):
            solver, fn = owner(), method()
            if solver is None or fn is None:  # pragma: no cover - SNES outlived them
                raise RuntimeError("the Newton solver of this SNES was collected")
            try:
                return fn(*args)
            except Exception as e:
                solver._callback_error = f"{type(e).__name__}: {e}"
                raise

        return call

    def _monitor(self, _snes, _it, norm):
        self._residuals.append(float(norm))

    def _converged(self, snes, it, norms):
        """PETSc's default test (``SNESConvergedDefault``: absolute, relative, step and
        divergence tolerances, NaN) plus the stall test; called by SNES each iteration
        with (‖x‖, ‖Δx‖, ‖F‖). The iteration limit stays with SNES."""
        R = PETSc.SNES.ConvergedReason
        xnorm, snorm, fnorm = norms
        rtol, atol, stol, _max_it = snes.getTolerances()
        if it == 0:
            self._stalled = False
            self._fnorms = []
        self._fnorms.append(float(fnorm))  # its own list: SNES may monitor after the test
        f, n = self._fnorms, self.stall_iterations
        if not math.isfinite(fnorm):
            return R.DIVERGED_FNORM_NAN
        if fnorm < atol:
            return R.CONVERGED_FNORM_ABS
        if it:
            if fnorm <= rtol * f[0]:
                return R.CONVERGED_FNORM_RELATIVE
            if snorm < stol * xnorm:
                return R.CONVERGED_SNORM_RELATIVE
            divtol = snes.getDivergenceTolerance()
            if divtol > 0 and fnorm > divtol * f[0]:
                return R.DIVERGED_DTOL
        if it >= 2 * n and min(f[-n:]) > 0.5 * min(f[:-n]):
            self._stalled = True
            return R.DIVERGED_DTOL
        return R.ITERATING

    def destroy(self):
        self.snes.destroy()
        for m in (self._Jr, self._xr, self._xfull, self._Ffull, self._x_lim, self._dx_lim):
            if m is not None:
                m.destroy()
        self._drop_options()
