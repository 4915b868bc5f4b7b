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
    the same to the bit here too)."""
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
    TowCsrAssembly(system.Jt_form, system.P, system.Vt).add_to(got)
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
