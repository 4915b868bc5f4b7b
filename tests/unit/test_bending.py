"""The hinge bending energy of the blank (materials/bending.py): Kirchhoff's ½ D κ² for a
cylinder along the grid, zero for rigid motions, the same on any number of ranks, and a
consistent tangent in the coupled system."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.cases.bias_extension import build_checkerboard
from dolfinx_preform.geometry import CheckerboardSpec
from dolfinx_preform.materials.bending import HingeBending
from dolfinx_preform.materials.tow import TowSection
from dolfinx_preform.materials.transition_medium import TransitionMedium
from dolfinx_preform.solver.system import CoupledSystem

from ..conftest import taylor_rates

import dolfinx.fem as fem  # isort: skip

SPEC = CheckerboardSpec(2.0, 1.0, 0.25)  # 8 × 4 square cells of h = 0.25 in
D = 2.0e-4  # lbf·in


def _mesh_and_u(comm):
    pm = build_checkerboard(SPEC, comm, ghost_facets=True)
    V = fem.functionspace(pm.membrane, ("Lagrange", 1, (3,)))
    return pm, V, fem.Function(V)


def _energy(bend, u):
    return u.function_space.mesh.comm.allreduce(fem.assemble_scalar(fem.form(bend.energy(u))))


def _bent(system, a: float = 1.0):
    """A bent state of ``system``'s blank (its solution vector), scaled by a."""
    x = system.u.x.petsc_vec.duplicate()
    n = system.Vs.dofmap.index_map.size_local
    X = system.Vs.tabulate_dof_coordinates()[:n]
    bent = np.stack(
        [0.05 * X[:, 1] ** 2, -0.03 * X[:, 0] * X[:, 1], 0.2 * np.sin(2 * X[:, 0]) * X[:, 1]],
        axis=1,
    )
    x.array[:] = a * bent.ravel()
    return x


@pytest.mark.parametrize("comm_name", ["self", "world"])
def test_a_cylinder_along_the_grid_stores_half_D_kappa_squared(comm_name):
    """X = (x, y, 0) → (R sin(x/R), y, R(1 − cos(x/R))): the quads stay flat, each of the
    nx − 1 hinges across the bend turns by θ = h/R along its length W, the hinges along x
    not at all; so Π_b = (nx − 1) W · ½ D · 4 sin²(θ/2) / h exactly, which is
    ½ D κ² · (nx − 1) h W → Kirchhoff's ½ D κ² per unit area as h → 0."""
    comm = MPI.COMM_SELF if comm_name == "self" else MPI.COMM_WORLD
    pm, V, u = _mesh_and_u(comm)
    R = 1.5
    X = V.tabulate_dof_coordinates()
    u.x.array[:] = np.stack(
        [R * np.sin(X[:, 0] / R) - X[:, 0], 0 * X[:, 1], R * (1 - np.cos(X[:, 0] / R))], axis=1
    ).ravel()
    bend = HingeBending(pm.membrane, D)
    h, nx, W = SPEC.cell, SPEC.nx, SPEC.width
    theta = h / R
    exact = (nx - 1) * W * 0.5 * D * 4 * math.sin(theta / 2) ** 2 / h
    assert _energy(bend, u) == pytest.approx(exact, rel=1e-10)
    kirchhoff = 0.5 * D / R**2 * (nx - 1) * h * W
    assert _energy(bend, u) == pytest.approx(kirchhoff, rel=theta**2 / 12 + 1e-9)


def test_rigid_motions_store_no_bending_energy(comm):
    pm, V, u = _mesh_and_u(comm)
    X = V.tabulate_dof_coordinates()
    c, s = math.cos(0.7), math.sin(0.7)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.array(
        [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    )
    u.x.array[:] = (X @ rot.T - X + np.array([0.3, -0.2, 1.1])).ravel()
    assert abs(_energy(HingeBending(pm.membrane, D), u)) < 1e-18


def test_bending_stiffness_must_be_positive():
    from dolfinx_preform.exceptions import InputError

    pm = build_checkerboard(SPEC, MPI.COMM_SELF)
    with pytest.raises(InputError, match=r"medium\.bending_stiffness"):
        HingeBending(pm.membrane, -1.0)


def test_the_coupled_tangent_with_bending_is_consistent(comm):
    """Taylor test on membrane + tows + bending (MIP off): second-order remainders."""
    pm = build_checkerboard(SPEC, comm, ghost_facets=True)
    bend = HingeBending(pm.membrane, 1.0e-2)
    system = CoupledSystem(pm, TransitionMedium, TowSection(), mip=False, extra=[bend.residual])
    x = _bent(system)
    d = x.duplicate()
    d.array[:] = np.random.default_rng(comm.rank).standard_normal(d.array.size) * 1e-3
    rem, rates = taylor_rates(system, x, d)
    assert min(rates) > 1.95, (rem, rates)


def test_the_csr_assembly_gives_petscs_matrix(comm):
    """CsrAssembly (DOLFINx's CSR, then the owned rows into the PETSc matrix) against
    ``dolfinx.fem.petsc.assemble_matrix`` on the shell tangent with bending (cells and
    interior facets) in a bent state: the same matrix to rounding (exactly, serially:
    the same element sums in the same order; at two ranks the ghost rows' sums meet in
    another order, measured 1.2e-16 relative in the infinity norm on the thesis blank,
    benchmarks/results/jacobian_assembly.json)."""
    import dolfinx.fem.petsc as fem_petsc
    import ufl
    from petsc4py import PETSc

    from dolfinx_preform.solver.system import CsrAssembly

    pm, V, u = _mesh_and_u(comm)
    X = V.tabulate_dof_coordinates()
    u.x.array[:] = np.stack(
        [0.05 * X[:, 1] ** 2, -0.03 * X[:, 0] * X[:, 1], 0.2 * np.sin(2 * X[:, 0]) * X[:, 1]],
        axis=1,
    ).ravel()
    v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
    form = fem.form(
        ufl.derivative(
            TransitionMedium(pm.membrane).residual(u, v)
            + HingeBending(pm.membrane, 0.01).residual(u, v),
            u,
            du,
        )
    )
    ref = fem_petsc.assemble_matrix(form)
    ref.assemble()
    J = fem_petsc.create_matrix(form)
    J.zeroEntries()
    CsrAssembly(form, J).insert(J)
    J.assemble()
    diff = J.copy()
    diff.axpy(-1.0, ref)
    tol = 0.0 if comm.size == 1 else 1e-13
    assert diff.norm(PETSc.NormType.INFINITY) <= tol * ref.norm(PETSc.NormType.INFINITY)
    assert ref.norm() > 0


def test_the_csr_assembly_translates_columns_into_a_wider_pattern(comm):
    """A cells-only form (the membrane's tangent) inserted into a matrix made from a form
    with interior facets too: its CSR's column map holds other ghosts than the matrix's
    local map (measured at two ranks on this 48 × 48 blank on DOLFINx 0.11: 219 against
    222 ghost columns on one rank; on 0.9 the matrix's map is the function space's), so
    the rows go in with global columns; the result is ``assemble_matrix``'s."""
    import dolfinx.fem.petsc as fem_petsc
    import ufl
    from petsc4py import PETSc

    from dolfinx_preform.solver.system import CsrAssembly

    pm = build_checkerboard(CheckerboardSpec(8.0, 8.0, 1 / 6), comm, ghost_facets=True)
    V = fem.functionspace(pm.membrane, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    X = V.tabulate_dof_coordinates()
    u.x.array[:] = np.stack([0.01 * X[:, 1] ** 2, 0 * X[:, 0], 0.05 * X[:, 0]], axis=1).ravel()
    v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
    cells = fem.form(ufl.derivative(TransitionMedium(pm.membrane).residual(u, v), u, du))
    wide = fem.form(ufl.inner(du, v) * ufl.dx + ufl.inner(ufl.avg(du), ufl.avg(v)) * ufl.dS)
    J, ref = fem_petsc.create_matrix(wide), fem_petsc.create_matrix(wide)
    ref.zeroEntries()
    fem_petsc.assemble_matrix(ref, cells)
    ref.assemble()
    J.zeroEntries()
    CsrAssembly(cells, J).insert(J)
    J.assemble()
    J.axpy(-1.0, ref)
    assert J.norm(PETSc.NormType.INFINITY) <= 1e-13 * ref.norm(PETSc.NormType.INFINITY)
    assert ref.norm() > 0


def test_a_lagged_bending_tangent_is_the_one_of_the_solves_first_iteration(comm):
    """``lagged_tangent = "bending"``: after ``begin_solve`` the first Jacobian is the full
    one; a later Jacobian of the same solve is the full one at its own state with the
    bending's interior-facet part taken back to the first state; the next solve's first
    Jacobian is the full one again. The residual does not lag. The lagged part is
    assembled on its own here (``assemble_matrix``), so the matrices agree to rounding."""
    import dolfinx.fem.petsc as fem_petsc
    from petsc4py import PETSc

    pm = build_checkerboard(SPEC, comm, ghost_facets=True)
    systems = {}
    for how in ("none", "bending"):
        bend = HingeBending(pm.membrane, 1.0e-2)
        systems[how] = CoupledSystem(
            pm, TransitionMedium, TowSection(), extra=[bend.residual], lagged_tangent=how
        )
    lag, ref = systems["bending"], systems["none"]
    part = lag._Js_parts[1]  # the lagged form, on lag's own state
    x1, x2 = _bent(lag), _bent(lag, 1.7)

    def jac(system, x):
        system.jacobian(None, x, system.J, system.J)
        return system.J.copy()

    def lagged_part(x):
        lag._set_state(x)
        A = fem_petsc.assemble_matrix(part)
        A.assemble()
        return A

    def close(A, B):
        D = A.copy()
        D.axpy(-1.0, B, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        return D.norm(PETSc.NormType.INFINITY) <= 1e-12 * B.norm(PETSc.NormType.INFINITY)

    lag.begin_solve()
    assert close(jac(lag, x1), jac(ref, x1))
    later = jac(lag, x2)
    expected = jac(ref, x2)
    B1, B2 = lagged_part(x1), lagged_part(x2)
    expected.axpy(1.0, B1, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
    expected.axpy(-1.0, B2, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
    assert close(later, expected)
    assert not close(later, jac(ref, x2))  # the lag is seen: the states differ enough
    lag.begin_solve()
    assert close(jac(lag, x2), jac(ref, x2))
    F_lag, F_ref = lag.F.duplicate(), ref.F.duplicate()
    lag.residual(None, x2, F_lag)
    ref.residual(None, x2, F_ref)
    F_lag.axpy(-1.0, F_ref)
    assert F_lag.norm() <= 1e-14 * F_ref.norm()


def test_lagged_bending_without_bending_is_the_full_tangent():
    """``"bending"`` on a system without interior-facet integrals lags nothing (the same
    path as ``"none"``); an unknown choice is refused naming the argument."""
    pm = build_checkerboard(SPEC, MPI.COMM_SELF)
    system = CoupledSystem(pm, TransitionMedium, TowSection(), lagged_tangent="bending")
    assert system._Js_parts is None
    with pytest.raises(ValueError, match="lagged_tangent = 'membrane': must be one of"):
        CoupledSystem(pm, TransitionMedium, TowSection(), lagged_tangent="membrane")
