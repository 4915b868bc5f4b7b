"""A finished run leaves nothing of PETSc behind (``solver/lifetime.py``), serially and at
two ranks, where petsc4py parks dropped parallel objects and, through them, the runs'
MPI communicators."""

import gc
import types

import dolfinx.fem as fem
import dolfinx.mesh as dmesh
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx_preform as dp
from dolfinx_preform.solver.lifetime import reachable_petsc_objects, release_run


def free_communicators() -> int:
    """How many more communicators this rank can make (MPICH allows 2048 a process),
    once the garbage collector has run (DOLFINx's objects hold theirs until collected)."""
    gc.collect()
    made = []
    try:
        while True:
            made.append(MPI.COMM_SELF.Dup())
    except MPI.Exception:
        pass
    for c in made:
        c.Free()
    return len(made)


def test_the_search_finds_the_run_s_parallel_objects_and_not_the_caller_s(comm):
    mesh = dmesh.create_unit_square(comm, 4, 4)
    u = fem.Function(fem.functionspace(mesh, ("Lagrange", 1)))
    mine = u.x.petsc_vec.duplicate()
    theirs = u.x.petsc_vec.duplicate()  # held by an object of another library: not followed
    run = {"u": u, "work": [mine], "caller": types.SimpleNamespace(vec=theirs)}
    found = reachable_petsc_objects(run)
    if comm.size == 1:
        assert found == []  # one rank: petsc4py destroys dropped objects itself
    else:
        assert {o.handle for o in found} == {u.x.petsc_vec.handle, mine.handle}
    assert release_run(run, comm=comm) == len(found)
    assert theirs.handle  # the caller's vector is alive
    if comm.size > 1:
        assert not mine.handle and not u.x.petsc_vec.handle
    theirs.destroy()
    mine.destroy()


def test_release_destroys_the_run_s_newton_solver(comm):
    snes = PETSc.SNES().create(comm)
    destroyed = []
    newton = types.SimpleNamespace(destroy=lambda: destroyed.append(snes.destroy()))
    release_run(types.SimpleNamespace(newton=newton), None, comm=comm)
    assert len(destroyed) == 1 and not snes.handle


def test_runs_one_after_another_take_no_communicators(shared_tmp, comm):
    """A study's runs in one process: before, each bias run took 6 of the 2048 at two
    ranks and each drape 4 (measured), and a study of a few hundred runs would have
    stopped with "Too many communicators". The first run may keep what stays for the
    process (compiled forms, PETSc's own); the later ones must take none."""
    quiet = {"output.fields": False, "output.plots": False}
    cases = [
        dp.build_case("bias-extension", {"mesh.cell": "2/3", "loading.max_elongation": 0.03}
                      | quiet),
        dp.build_case("drape", {"mesh.cell": "1/2", "loading.max_penetration": 0.06} | quiet),
    ]  # fmt: skip
    for i, case in enumerate(cases):
        dp.run(case, shared_tmp / f"warm_{i}", comm)
    before = free_communicators()
    for rep in range(2):
        for i, case in enumerate(cases):
            assert dp.run(case, shared_tmp / f"run_{rep}_{i}", comm).status == "completed"
    taken = comm.allreduce(before - free_communicators(), op=MPI.MAX)
    assert taken <= 0


def test_ranks_that_hold_different_objects_leave_them_and_do_not_hang(comm, caplog):
    """A rank-dependent run (here: a vector only rank 0 holds) would put the collective
    clean-up out of step: every rank leaves its objects to the garbage collector."""
    mesh = dmesh.create_unit_square(comm, 2, 2)
    u = fem.Function(fem.functionspace(mesh, ("Lagrange", 1)))
    extra = u.x.petsc_vec.duplicate()
    run = {"u": u, "extra": [extra] if comm.rank == 0 else []}
    with caplog.at_level("WARNING", logger="dolfinx_preform.solver.lifetime"):
        assert release_run(run, comm=comm) == 0
    assert extra.handle and u.x.petsc_vec.handle  # left alive, on every rank
    if comm.size > 1:
        assert "different PETSc objects" in caplog.text
    extra.destroy()


def test_a_picture_that_fails_on_rank_0_fails_the_run_on_every_rank(shared_tmp, comm, monkeypatch):
    """The pictures are drawn on rank 0 only, before the collective release: a failure
    there must reach every rank (else the others would wait in the release for ever)."""
    import pytest

    import dolfinx_preform.cases.drape_runner as drape_runner

    def broken(*_args):
        raise OSError("disk full")

    monkeypatch.setattr(drape_runner, "_plots", broken)
    case = dp.build_case("drape", {"mesh.cell": "1/2", "loading.max_penetration": 0.06})
    with pytest.raises(OSError, match="disk full"):
        dp.run(case, shared_tmp / "broken", comm)
