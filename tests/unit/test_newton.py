"""The Newton wrapper on a one-unknown toy system whose Newton iteration is known in
closed form: the stall test (``stall_iterations``), failures in the callbacks."""

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.solver.newton import NewtonSolver

from petsc4py import PETSc  # isort: skip


class Cubic:
    """f(x) = x³ − 2x + 2 on COMM_SELF: Newton from x = 0 cycles 0 → 1 → 0 → … for ever
    (f = 2, 1, 2, 1, …); from x = −2 it converges to the real root −1.7693."""

    def __init__(self):
        self.Vs = SimpleNamespace(mesh=SimpleNamespace(comm=MPI.COMM_SELF))
        self.F = PETSc.Vec().createSeq(1, comm=MPI.COMM_SELF)
        self.J = PETSc.Mat().createAIJ([1, 1], nnz=1, comm=MPI.COMM_SELF)
        self.J.setUp()

    def residual(self, _snes, x, F):
        v = x.getArray(readonly=True)[0]
        F.setValue(0, v**3 - 2 * v + 2)
        F.assemble()

    def jacobian(self, _snes, x, J, _P):
        v = x.getArray(readonly=True)[0]
        J.setValue(0, 0, 3 * v**2 - 2)
        J.assemble()


def _solve_once(newton, system, x0):
    """One solve of ``system`` from x = ``x0``; the solver destroyed after it. Returns the
    result and the final x."""
    x = system.F.duplicate()
    x.set(x0)
    try:
        return newton.solve(x), x.getArray()[0]
    finally:
        newton.destroy()


def _solve(x0, stall, max_it=20):
    system = Cubic()
    return _solve_once(
        NewtonSolver(system, {"snes_max_it": max_it}, stall_iterations=stall), system, x0
    )


def test_a_cycling_newton_runs_to_its_limit_without_the_stall_test():
    res, _x = _solve(0.0, stall=0)
    assert not res.converged and res.reason == "DIVERGED_MAX_IT"
    assert res.iterations == 20
    assert res.residuals[:4] == pytest.approx([2.0, 1.0, 2.0, 1.0])


@pytest.mark.parametrize("n", [2, 3, 5])
def test_the_stall_test_stops_a_cycle_after_2n_iterations(n):
    """The residuals 2, 1, 2, 1, …: from iteration 2N on the last N never fall below half
    the best before them (1), so the solve stops there, at iteration 2N."""
    res, _x = _solve(0.0, stall=n)
    assert not res.converged and res.reason == "STALLED"
    assert res.iterations == 2 * n


def test_the_stall_test_keeps_a_converging_solve_as_petsc_runs_it():
    plain, x_plain = _solve(-2.0, stall=0)
    watched, x_watched = _solve(-2.0, stall=2)
    assert plain.converged and watched.converged
    assert watched.reason == plain.reason and watched.iterations == plain.iterations
    assert watched.residuals == plain.residuals
    assert x_watched == x_plain
    assert x_plain == pytest.approx(-1.769292354238631, rel=1e-9)  # the cubic's real root
    assert abs(x_plain**3 - 2 * x_plain + 2) < 1e-9


@pytest.mark.parametrize("bad", [-1, 1.5])
def test_stall_iterations_must_be_a_non_negative_integer(bad):
    with pytest.raises(ValueError, match="stall_iterations"):
        NewtonSolver(Cubic(), stall_iterations=bad)


def test_stall_iterations_is_a_checked_case_key():
    from dolfinx_preform.config import load_case
    from dolfinx_preform.exceptions import InputError

    assert load_case("drape", overrides=["solver.stall_iterations=4"]).solver.stall_iterations == 4
    with pytest.raises(InputError, match=r"solver\.stall_iterations"):
        load_case("drape", overrides=["solver.stall_iterations=-1"])
    assert load_case("bias-extension").solver.stall_iterations == 0  # off by default


def test_an_exception_in_a_callback_is_named_in_the_reason():
    """petsc4py turns a Python exception in the residual into a PETSc error and drops its
    text; the result keeps the message, so a failed step says what went wrong."""

    class Broken(Cubic):
        def residual(self, _snes, x, F):
            raise FloatingPointError("a node left the tool's domain")

    system = Broken()
    res, _x = _solve_once(NewtonSolver(system), system, 0.0)
    assert not res.converged
    # the code is 101 (PETSC_ERR_PYTHON) with petsc4py 3.26, -1 with Debian's 3.22
    assert res.reason.startswith("PETSc error ")
    assert res.reason.endswith(" (FloatingPointError: a node left the tool's domain)")


@pytest.mark.parametrize("call", [1, 2, 3])
def test_a_solve_after_an_exception_inside_snes_still_works(call):
    """An exception in the residual at its ``call``-th evaluation aborts that solve; the
    next solves from the same start converge. Before the SNES was replaced after a PETSc
    error, an exception after the first evaluation (calls 2, 3: inside SNES' iteration)
    left SNES' own vectors locked, and every later solve failed with PETSc error 73 (as
    the thesis-mesh drape did at 1.5976 in, down to min_step)."""

    class Flaky(Cubic):
        calls = 0

        def residual(self, snes, x, F):
            Flaky.calls += 1
            if Flaky.calls == call:
                raise RuntimeError("once")
            super().residual(snes, x, F)

    system = Flaky()
    newton = NewtonSolver(system)
    try:
        results = []
        for _ in range(3):
            x = system.F.duplicate()
            x.set(-2.0)
            results.append(newton.solve(x))
    finally:
        newton.destroy()
    assert not results[0].converged and "RuntimeError: once" in results[0].reason
    assert all(r.converged and r.iterations == results[1].iterations for r in results[1:])
    assert newton.rebuilds == 1


class Linear:
    """f(x) = x − 1 on the communicator's ranks (``n`` unknowns each): Newton's full
    update lands on the root; an update scaled by α leaves the residual times 1 − α."""

    def __init__(self, comm, n=1):
        self.Vs = SimpleNamespace(mesh=SimpleNamespace(comm=comm))
        self.F = PETSc.Vec().createMPI((n, PETSc.DECIDE), comm=comm)
        self.J = PETSc.Mat().createAIJ(((n, None), (n, None)), nnz=1, comm=comm)
        self.J.setUp()
        self.u = SimpleNamespace(x=SimpleNamespace(petsc_vec=self.F))

    def residual(self, _snes, x, F):
        x.copy(F)
        F.shift(-1.0)

    def jacobian(self, _snes, x, J, _P):
        lo, hi = J.getOwnershipRange()
        for r in range(lo, hi):
            J.setValue(r, r, 1.0)
        J.assemble()


@pytest.mark.parametrize("alpha, expected", [(0.5, 0.5), (1e-3, 0.05), (2.0, 1.0)])
def test_a_step_limiter_scales_every_update_by_its_smallest_factor(comm, alpha, expected):
    """``step_limiter``: each update is scaled by the limiter's α, the smallest over the
    ranks (rank 0 asks for ``alpha``, the others for more), clamped to
    [MIN_STEP_SCALE, 1]: on f = x − 1 the residual falls by 1 − α an iteration. The
    limiter sees the iterate and the update Δx = −y."""
    from dolfinx_preform.solver.newton import MIN_STEP_SCALE

    assert MIN_STEP_SCALE == 0.05
    system = Linear(comm)
    seen = []

    def limiter(x, dx):
        seen.append((x.getArray()[0], dx.getArray()[0]))
        return alpha if comm.rank == 0 else 1.5 * alpha

    newton = NewtonSolver(system, {"snes_max_it": 3}, step_limiter=limiter)
    res, _x = _solve_once(newton, system, 0.0)
    r = res.residuals
    ratios = [b / a for a, b in itertools.pairwise(r)]
    assert ratios == pytest.approx([1 - expected] * len(ratios), abs=1e-12)
    assert seen[0] == pytest.approx((0.0, 1.0))  # from x = 0 the update is +1
    assert newton.scaled_updates == (len(seen) if expected < 1 else 0)


def test_a_step_limiter_that_raises_on_one_rank_fails_the_solve_on_every_rank(comm):
    """The limiter's factor is reduced over the ranks inside SNES's callback: a limiter
    that raises on rank 0 only must not leave the other ranks waiting in the reduction.
    Every rank's solve fails, rank 0's naming the limiter's error."""
    system = Linear(comm)

    def limiter(_x, _dx):
        if comm.rank == 0:
            raise ValueError("limit = 0: must be > 0 in")
        return 1.0

    res, _x = _solve_once(NewtonSolver(system, step_limiter=limiter), system, 0.0)
    assert not res.converged
    if comm.rank == 0:
        assert res.reason.endswith("(ValueError: limit = 0: must be > 0 in)")
    else:
        assert "the step limiter failed on another rank" in res.reason


def test_a_step_limiter_sees_the_full_iterate_and_update_of_a_reduced_newton(comm):
    """With a reduction u = S ũ Newton iterates on ũ, and the limiter must see the full
    system's x = S ũ and Δx = −S y. Two nodes per rank tied to each other (u_a = u_b, so
    6 unknowns become 3 per rank), f = x − 1 (whose root 1 lies in the subspace): from 0
    the limiter sees x = 0 and Δx = 1 in all 6 entries, and halving every update leaves
    the residual halved each iteration."""
    from dolfinx_preform.solver.newton import REDUCED_MUMPS
    from dolfinx_preform.solver.reduction import Reduction

    size = comm.size
    pairs = np.array([(2 * r, 2 * r + 1) for r in range(size)])
    reduction = Reduction(comm, [2] * size, pairs, np.repeat(np.eye(3)[None], size, axis=0))
    system = Linear(comm, n=6)
    seen = []

    def limiter(x, dx):
        seen.append((x.getArray().copy(), dx.getArray().copy()))
        return 0.5

    newton = NewtonSolver(
        system, {**REDUCED_MUMPS, "snes_max_it": 3}, reduction=reduction, step_limiter=limiter
    )
    try:
        res, _x = _solve_once(newton, system, 0.0)
    finally:
        reduction.destroy()
    assert len(seen) == 3
    np.testing.assert_allclose(seen[0][0], 0.0, atol=1e-15)
    np.testing.assert_allclose(seen[0][1], 1.0, rtol=1e-14)
    np.testing.assert_allclose(seen[1][0], 0.5, rtol=1e-14)  # the halved first update
    r = res.residuals
    assert [b / a for a, b in itertools.pairwise(r)] == pytest.approx([0.5] * 3, abs=1e-12)


def test_the_reduced_tangent_s_product_is_petsc_s_default_to_the_bit():
    """The reduced tangent Sᵀ J S is made by PETSc's ``rap`` algorithm on one rank
    (``newton._ptap``; its speed is measured in docs/drape.md, "The
    reduced tangent's product, serially", not here): on a random sparse
    J and an S with one to three entries a row (as on the mirror lines, 1/√2 and such)
    it has PETSc's default product's pattern and values to the bit, on first creation
    and repeated into the same matrix, and the global option it sets is gone afterwards,
    also when the product fails. At two ranks (parallel AIJ) PETSc's own choice is kept,
    and the same checks hold."""
    from dolfinx_preform.solver.newton import _ptap

    comm = MPI.COMM_WORLD
    n, m = 60, 25
    rng = np.random.default_rng(5)
    dense = rng.standard_normal((n, n)) * (rng.random((n, n)) < 0.1) + 10 * np.eye(n)
    S_dense = np.zeros((n, m))
    for i in range(n):
        cols = rng.choice(m, rng.integers(1, 4), replace=False)
        S_dense[i, cols] = rng.choice([-1.0, 1.0], len(cols)) / np.sqrt(rng.integers(1, 4))

    def aij(a):
        M = PETSc.Mat().createAIJ(a.shape, comm=comm)
        M.setUp()
        r0, r1 = M.getOwnershipRange()
        for i in range(r0, r1):
            cols = np.flatnonzero(a[i]).astype(PETSc.IntType)
            M.setValues(i, cols, a[i, cols])
        M.assemble()
        return M

    J, S = aij(dense), aij(S_dense)
    C = _ptap(J, S)
    assert not PETSc.Options().hasName("matptap_via")
    for _ in range(2):
        reference = J.ptap(S)
        for got, want in zip(C.getValuesCSR(), reference.getValuesCSR(), strict=True):
            np.testing.assert_array_equal(got, want)
        J.scale(1.5)
        J.ptap(S, result=C)
    wrong = aij(np.ones((m, 3)))  # m rows where J has n columns
    with pytest.raises(PETSc.Error):
        _ptap(J, wrong)
    assert not PETSc.Options().hasName("matptap_via")


def test_an_option_petsc_refuses_is_an_input_error_naming_it():
    """An option PETSc cannot take (a monitor viewer named "true") is an InputError on
    solver.petsc_options that quotes PETSc's reason; the options the solver put into
    PETSc's database are taken out again, one set beforehand (the command line) stays."""
    from dolfinx_preform.exceptions import InputError

    opts = PETSc.Options()
    opts["refused_snes_max_it"] = 7  # as if from the command line
    try:
        with pytest.raises(InputError) as e:
            NewtonSolver(Cubic(), {"snes_monitor": "true"}, prefix="refused_")
        assert e.value.field == "solver.petsc_options"
        assert "Unsupported viewer true" in e.value.message
        assert not opts.hasName("refused_snes_monitor")
        assert not opts.hasName("refused_snes_rtol")  # a default the solver had set
        assert opts.getInt("refused_snes_max_it") == 7
    finally:
        opts.delValue("refused_snes_max_it")


def test_a_dropped_solver_is_collected_with_its_snes():
    """SNES keeps its callbacks in C, out of sight of Python's garbage collector: held
    strongly they made a cycle (solver → SNES → callback → solver) that kept every run
    alive with its meshes and MPI communicators (a study of ~60 runs in one process then
    exhausted MPICH's 2048). Function, Jacobian, monitor and convergence test are set
    here (the line-search pre-check goes through the same wrapper)."""
    import gc
    import weakref

    system = Cubic()
    newton = NewtonSolver(system, stall_iterations=2)
    x = system.F.duplicate()
    x.set(-2.0)
    res = newton.solve(x)  # not destroyed after (as _solve_once does)
    assert res.converged and res.residuals  # the callbacks ran through the weak wrappers
    alive = weakref.ref(newton)
    del newton
    gc.collect()
    assert alive() is None


@pytest.mark.parametrize("solved", [False, True])
def test_a_dropped_solver_takes_its_options_out_of_petsc(solved):
    """Options a solver put into PETSc's database and nobody read (a solver that never
    solved: the inner PC's options are read at the first factorisation) were listed by
    PETSc as "Option left" warnings at the end of every test process; a solver dropped
    without destroy() now deletes them when it is collected, as destroy() does."""
    import gc

    system = Cubic()
    newton = NewtonSolver(system, prefix="dropped_")
    opts = PETSc.Options()
    assert opts.hasName("dropped_redistribute_mat_mumps_icntl_14")
    if solved:
        x = system.F.duplicate()
        x.set(-2.0)
        assert newton.solve(x).converged
    del newton
    gc.collect()
    assert not [k for k in opts.getAll() if k.startswith("dropped_")]
