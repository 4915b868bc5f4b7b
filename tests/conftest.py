"""Shared fixtures. Tests run serially and under ``mpiexec -n 2`` (scripts/pytest_mpi.py)."""

import contextlib
import gc
import math
import shutil
import tempfile
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
import numpy as np
import pytest
from hypothesis import settings
from mpi4py import MPI

from dolfinx_preform import compat
from dolfinx_preform.geometry import CheckerboardSpec, write_checkerboard_msh

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _collective_cleanup():
    """PETSc destructors are collective: collect garbage and sync ranks after each test."""
    yield
    gc.collect()
    MPI.COMM_WORLD.barrier()


@pytest.fixture
def comm():
    return MPI.COMM_WORLD


@pytest.fixture
def shared_tmp():
    """A temporary directory made by rank 0 and shared by all ranks."""
    comm = MPI.COMM_WORLD
    path = tempfile.mkdtemp(prefix="preform-test-") if comm.rank == 0 else None
    path = Path(comm.bcast(path, root=0))
    yield path
    comm.barrier()
    if comm.rank == 0:
        shutil.rmtree(path, ignore_errors=True)


def taylor_rates(system, x, d, steps=(1e-2, 1e-3, 1e-4)):
    """Remainders |F(x + e d) - F(x) - e J(x) d| and their decay per decade of e.

    A consistent tangent gives rates of 2 (100x per decade).
    """
    F0 = x.duplicate()
    system.residual(None, x, F0)
    system.jacobian(None, x, system.J, system.J)
    Jd = x.duplicate()
    system.J.mult(d, Jd)
    rem = []
    for e in steps:
        xe = x.copy()
        xe.axpy(e, d)
        Fe = x.duplicate()
        system.residual(None, xe, Fe)
        rem.append((Fe - F0 - e * Jd).norm())
    return rem, [math.log10(rem[i] / rem[i + 1]) for i in range(len(rem) - 1)]


def one_quad_mesh(comm):
    """The unit square as one quadrilateral in 3D (all on rank 0)."""
    x = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    cells = np.array([[0, 1, 2, 3]], dtype=np.int64)
    if comm.rank != 0:
        x, cells = np.empty((0, 3)), np.empty((0, 4), np.int64)
    return compat.create_mesh(comm, cells, x, compat.coordinate_element(3))


def serial_only():
    return pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="runs serially only")


@pytest.fixture
def msh_file(shared_tmp):
    """Write a checkerboard .msh on rank 0 and return its path on every rank."""

    def make(length=4.0, width=2.0, cell=0.5, fiber_angle=45.0, name="preform.msh"):
        path = shared_tmp / name
        write_checkerboard_msh(
            CheckerboardSpec(length, width, cell, fiber_angle), path, comm=MPI.COMM_WORLD
        )
        MPI.COMM_WORLD.barrier()
        return path

    return make


# Same examples on every rank and every run; no example database written into the tree.
settings.register_profile("preform", derandomize=True, database=None, deadline=None)
settings.load_profile("preform")
