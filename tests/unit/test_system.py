"""Coupled truss + membrane system: consistent tangent, Newton rates, MIP."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.geometry import CheckerboardSpec, checkerboard_model, gmsh_session
from dolfinx_preform.materials.tow import TowSection
from dolfinx_preform.materials.transition_medium import TransitionMedium
from dolfinx_preform.mesh import load_preform
from dolfinx_preform.solver.system import CoupledSystem

from ..conftest import taylor_rates


def _system(comm, mip, tow_E=10.0e6):
    with gmsh_session():
        checkerboard_model(CheckerboardSpec(2.0, 1.0, 0.25), comm=comm)
        pm = load_preform(None, comm)
    return CoupledSystem(pm, TransitionMedium, TowSection(E=tow_E), mip=mip)


def _deformed_state(system):
    x = system.u.x.petsc_vec.duplicate()
    n = system.Vs.dofmap.index_map.size_local
    X = system.Vs.tabulate_dof_coordinates()[:n]
    x.array[:] = np.stack(
        [
            0.15 * X[:, 0] + 0.05 * np.sin(3 * X[:, 1]),
            -0.3 * X[:, 1] + 0.04 * X[:, 0] ** 2,
            0.02 * np.sin(X[:, 0]) * X[:, 1],
        ],
        axis=1,
    ).ravel()
    return x


def test_jacobian_is_the_derivative_of_the_residual(comm):
    """Taylor test: |F(x + e d) - F(x) - e J d| = O(e^2) (exact tangent, MIP off)."""
    system = _system(comm, mip=False)
    x = _deformed_state(system)
    d = x.duplicate()
    d.array[:] = np.random.default_rng(comm.rank).standard_normal(d.array.size) * 1e-3
    rem, rates = taylor_rates(system, x, d)
    assert min(rates) > 1.95, (rem, rates)  # second order: 100x per decade


def test_residual_combines_membrane_and_tows(comm):
    """F = F_s + P^T F_t: the tows' share is P^T of the tow-mesh residual."""
    system = _system(comm, mip=False)
    x = _deformed_state(system)
    F = x.duplicate()
    system.assemble_unconstrained_residual(x, F)
    Fs = x.duplicate()
    import dolfinx.fem.petsc as fp
    from petsc4py import PETSc

    with Fs.localForm() as fl:
        fl.set(0.0)
    fp.assemble_vector(Fs, system.Fs_form)
    Fs.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    tow_part = F - Fs
    PtFt = x.duplicate()
    system.P.multTranspose(system.Ft, PtFt)
    assert (tow_part - PtFt).norm() <= 1e-12 * PtFt.norm()
    assert PtFt.norm() > 1.0  # the tows carry load in this state


@pytest.fixture
def bias_case():
    from dolfinx_preform.config import load_case

    def make(**sets):
        items = [f"{k}={v}" for k, v in sets.items()]
        return load_case("bias-extension", overrides=items)

    return make


def test_newton_converges_quadratically_within_a_stage(comm, bias_case):
    """Soft tows (1 psi) and the exact tangent: Newton's order on the residual is ~2."""
    from dolfinx_preform.cases.bias_extension import BiasExtension

    case = bias_case(
        **{
            "mesh.length": 4.0,
            "mesh.width": 2.0,
            "mesh.cell": 0.25,
            "tows.E": 1.0,
            "solver.mip": "false",
            "solver.rtol": 1e-14,
            "solver.atol": 1e-13,
            "loading.max_elongation": 0.05,
            "loading.output_levels": "[]",
            "loading.initial_step": 0.05,
            "loading.max_step": 0.05,
        }
    )
    run = BiasExtension(case, comm)
    res = []
    run.run(on_step=lambda row, milestone, newton: res.append(newton.residuals))
    r = [v for v in res[0] if v > 1e-12]
    # order estimates log(r_{k+1}/r_k) / log(r_k/r_{k-1}) over the last iterations
    orders = [math.log(r[k + 1] / r[k]) / math.log(r[k] / r[k - 1]) for k in range(1, len(r) - 1)]
    assert max(orders[-2:]) > 1.8, (r, orders)


def test_mip_changes_iterations_not_the_solution(comm, bias_case):
    from dolfinx_preform.cases.bias_extension import BiasExtension

    sets = {
        "mesh.length": 4.0,
        "mesh.width": 2.0,
        "mesh.cell": 0.25,
        "loading.max_elongation": 0.04,
        "loading.output_levels": "[]",
        "loading.initial_step": 0.02,
        "loading.max_step": 0.02,
        "solver.rtol": 1e-12,
        "solver.atol": 1e-10,
    }
    out = {}
    for mip in ("true", "false"):
        run = BiasExtension(bias_case(**sets, **{"solver.mip": mip}), comm)
        o = run.run()
        assert o.status == "completed"
        out[mip] = (o, run.system.u.x.array.copy())
    (o_mip, u_mip), (o_exact, u_exact) = out["true"], out["false"]
    assert np.abs(u_mip - u_exact).max() <= 1e-8 * np.abs(u_exact).max()
    f_mip = [h["force"] for h in o_mip.history]
    f_exact = [h["force"] for h in o_exact.history]
    np.testing.assert_allclose(f_mip, f_exact, rtol=1e-7)
    assert o_mip.newton_iterations < o_exact.newton_iterations
    if MPI.COMM_WORLD.rank == 0:
        print(f"Newton iterations, 2 steps to 4 %: MIP {o_mip.newton_iterations}, "
              f"exact tangent {o_exact.newton_iterations}")  # fmt: skip


def test_tows_added_from_their_csr_are_the_product_pt_jt_p(comm):
    """TowCsrAssembly adds Pᵀ J_t P into a matrix by renumbering J_t's CSR rows and
    columns through the injection P; against PETSc's product of the assembled J_t: the
    same entries to the bit serially (each is the same sum in the same order), and to
    round-off at two ranks (the stash may sum the ghost rows in another order; measured:
    the same to the bit here too). The checkerboard's partition keeps each tow on one
    rank; a tow cut by a rank boundary is the next test's."""
    import dolfinx.fem.petsc as fp
    from petsc4py import PETSc

    from dolfinx_preform.solver.system import TowCsrAssembly

    system = _system(comm, mip=False)
    x = _deformed_state(system)
    system._set_state(x)
    Jt = fp.create_matrix(system.Jt_form)
    Jt.zeroEntries()
    fp.assemble_matrix(Jt, system.Jt_form)
    Jt.assemble()
    want = Jt.ptap(system.P)
    got = fp.create_matrix(system.Js_form)  # Pᵀ J_t P's pattern lies in J_s's
    got.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)  # nothing in it yet
    TowCsrAssembly(system.Jt_form, system.P).add_to(got)
    got.assemble()
    scale = want.norm(PETSc.NormType.INFINITY)
    assert scale > 1e3  # the tows are stretched and stiff
    rows = range(*got.getOwnershipRange())
    diff = got.copy()
    diff.axpy(-1.0, want, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
    if comm.size == 1:
        for r in rows:  # entry by entry, where the product has them
            cols, vals = want.getRow(r)
            np.testing.assert_array_equal(got.getValues([r], cols)[0], vals)
        assert diff.norm(PETSc.NormType.INFINITY) == 0.0
    else:
        assert diff.norm(PETSc.NormType.INFINITY) <= 1e-14 * scale
    for m in (Jt, want, got, diff):
        m.destroy()


def test_tows_cut_by_a_rank_boundary_are_added_as_the_product(comm):
    """A chain of 2-node trusses in 3D cut by the rank boundaries (DOLFINx's interval
    mesh, no ghost cells): its CSR's column map holds ghost dofs that the function space
    does not, which must get their membrane numbers too. Here the "membrane" is the
    chain itself, renumbered through a P built from the node indices as the drape's is;
    against PETSc's Pᵀ J_t P to 1e-14 (to the bit serially)."""
    import dolfinx.fem as fem
    import dolfinx.fem.petsc as fp
    import dolfinx.mesh as dmesh
    import ufl
    from petsc4py import PETSc

    from dolfinx_preform.coupling import injection_matrix
    from dolfinx_preform.solver.system import TowCsrAssembly

    n = 40
    chain = dmesh.create_interval(comm, n, [0.0, 2.0], ghost_mode=dmesh.GhostMode.none)
    V = fem.functionspace(chain, ("Lagrange", 1, (3,)))
    P = injection_matrix(V, V, n + 1)
    u, v, du = fem.Function(V), ufl.TestFunction(V), ufl.TrialFunction(V)
    X = V.tabulate_dof_coordinates()
    u.x.array[:] = np.column_stack([0.1 * X[:, 0] ** 2, np.sin(X[:, 0]), 0 * X[:, 0]]).ravel()
    k = 1.0 + ufl.dot(u, u)  # a tangent that depends on the state, entries all different
    form = fem.form(k * ufl.inner(ufl.grad(du), ufl.grad(v)) * ufl.dx)
    Jt = fp.create_matrix(form)
    Jt.zeroEntries()
    fp.assemble_matrix(Jt, form)
    Jt.assemble()
    want = Jt.ptap(P)
    got = fp.create_matrix(form)
    got.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
    tow = TowCsrAssembly(form, P)
    cols = tow.A.index_map(1)
    extra = cols.num_ghosts - V.dofmap.index_map_bs * V.dofmap.index_map.num_ghosts
    if comm.size > 1:  # the case this test is for: more ghost columns than ghost dofs
        assert comm.allreduce(extra, op=MPI.MAX) > 0
    tow.add_to(got)
    got.assemble()
    diff = got.copy()
    diff.axpy(-1.0, want, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    scale = want.norm(PETSc.NormType.INFINITY)
    assert scale > 10.0
    assert diff.norm(PETSc.NormType.INFINITY) <= (0.0 if comm.size == 1 else 1e-14) * scale
    for m in (Jt, want, got, diff, P):
        m.destroy()
