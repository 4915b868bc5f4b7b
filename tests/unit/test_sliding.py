"""Sliding tows (the lock-releasing variant): consistent tangent, and it passes the
thesis model's kinematic limit."""

import numpy as np

from dolfinx_preform.cases.bias_extension import BiasExtension
from dolfinx_preform.config import load_case

from ..conftest import taylor_rates


def _case(**sets):
    base = {"model.formulation": "sliding", "mesh.cell": "2/3"}
    return load_case("bias-extension", overrides=[f"{k}={v}" for k, v in (base | sets).items()])


def test_sliding_jacobian_is_the_derivative_of_the_residual(comm):
    """Taylor test on the monolithic [membrane | tow] system (exact tangent, MIP off)."""
    run = BiasExtension(_case(**{"solver.mip": "false"}), comm)
    s = run.system
    s.set_dirichlet([], [])
    rng = np.random.default_rng(comm.rank)
    x = s.create_vector()
    x.array[:] = rng.standard_normal(x.array.size) * 1e-3
    d = x.duplicate()
    d.array[:] = rng.standard_normal(d.array.size) * 1e-3
    rem, rates = taylor_rates(s, x, d)
    assert min(rates) > 1.95, (rem, rates)


def test_sliding_run_before_jamming_agrees_with_the_thesis_model(comm):
    """To 15 % (cell 2/3 in), the sliding variant converges with every quad convex, its
    centre angle stays within 1° of the thesis model's and the tows slide along the
    membrane (measured: 33.70° against 33.28° at 10 %; 0.07 in slid along a tow at 15 %).

    Measured beyond (benchmarks/bias_extension_sliding.py, not tested here): on the
    thesis mesh (cell 1/6 in) the defaults reach 30 % with every quad convex (the thesis
    model stops at 19.3 %); half the penalty changes force by up to 1.7 % and the angle by
    up to 0.1°, twice the penalty makes Newton fail at 21.1 %."""
    sets = {"loading.max_elongation": 0.15}
    run = BiasExtension(_case(**sets), comm)
    sliding = run.run()
    thesis = BiasExtension(_case(**sets, **{"model.formulation": "thesis"}), comm).run()
    assert sliding.status == "completed", sliding.reason
    assert all(r["min_jacobian"] > 0 for r in sliding.history)
    a_s = {round(r["elongation"], 6): r["center_half_angle"] for r in sliding.history}
    a_t = {round(r["elongation"], 6): r["center_half_angle"] for r in thesis.history}
    assert abs(a_s[0.1] - a_t[0.1]) < 1.0
    assert sliding.history[-1]["max_sliding"] > 0.0
    # the fiber-angle field (taken from the tows, not the quads' diagonals) agrees with
    # the history's centre angle (mean tow directions in the same central region)
    run._fiber_angle()
    vals = run.angle.x.array[run._central]
    field_half = 0.5 * comm.allreduce(float(vals.sum())) / comm.allreduce(len(vals))
    assert abs(field_half - sliding.history[-1]["center_half_angle"]) < 0.25


def test_sliding_monolithic_jacobian_equals_the_block_products(comm):
    """J assembled straight into the AIJ matrix (the w rows and columns placed by the
    local-to-global map) equals [[J_s + Pᵀ K_ww P, Pᵀ K_wt], [K_tw P, K_tt]] formed with
    PETSc products and a MatNest → AIJ conversion (the former assembly), at a general
    state, with the same sparsity."""
    import dolfinx.fem.petsc as fem_petsc
    from petsc4py import PETSc

    run = BiasExtension(_case(), comm)
    s = run.system
    s.set_dirichlet([], [])
    x = s.create_vector()
    lo, hi = x.getOwnershipRange()
    x.array[:] = 1e-3 * np.sin(1.7 * np.arange(lo, hi))  # the same state at any rank count
    nnz0 = s.J.getInfo()["nz_allocated"]
    s.jacobian(None, x, s.J, s.J)
    s.jacobian(None, x, s.J, s.J)  # a second assembly adds nothing to the first
    blocks = {}
    for key, form in (
        ("ss", s.Js_form),
        ("tt", s.Ktt_form),
        ("tw", s.Ktw_form),
        ("wt", s.Kwt_form),
        ("ww", s.Kww_form),
    ):
        blocks[key] = fem_petsc.assemble_matrix(form)
        blocks[key].assemble()
    P = s.P
    blocks["ss"].axpy(1.0, blocks["ww"].ptap(P))
    nest = PETSc.Mat().createNest(
        [[blocks["ss"], P.transposeMatMult(blocks["wt"])], [blocks["tw"].matMult(P), blocks["tt"]]],
        isrows=[s.is_s, s.is_t],
        iscols=[s.is_s, s.is_t],
        comm=s.preform.comm,
    )
    ref = nest.convert("aij", out=PETSc.Mat())
    scale = ref.norm(PETSc.NormType.FROBENIUS)
    ref.axpy(-1.0, s.J, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    assert ref.norm(PETSc.NormType.FROBENIUS) <= 1e-13 * scale
    assert s.J.getInfo()["nz_allocated"] == nnz0


def test_sliding_newton_stops_diverging_attempts_and_options_override(comm):
    """The sliding system turns on SNES' divergence test (10⁶ times the initial residual:
    its failed attempts diverge, see SlidingSystem.newton_defaults); the thesis model keeps
    it off, and the case's ``solver.petsc_options`` win over the system's default."""
    sliding = BiasExtension(_case(), comm)
    assert sliding.newton.snes.getDivergenceTolerance() == 1e6
    thesis = BiasExtension(_case(**{"model.formulation": "thesis"}), comm)
    assert thesis.newton.snes.getDivergenceTolerance() == 1e300
    mine = BiasExtension(
        _case(**{"solver.petsc_options": "{snes_divergence_tolerance = 1e8}"}), comm
    )
    assert mine.newton.snes.getDivergenceTolerance() == 1e8
