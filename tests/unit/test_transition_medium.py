"""The DOLFINx transition-medium law against the reference material point (one element)."""

import dolfinx.fem as fem
import numpy as np
import pytest
import scipy.linalg
from mpi4py import MPI

from dolfinx_preform.materials.reference import TransitionMediumParameters, drive
from dolfinx_preform.materials.transition_medium import TransitionMedium

from ..conftest import one_quad_mesh


def _path(n):
    """Homogeneous maps A(t): transverse compaction to stretch e^-1.05 (through all three
    stages: thresholds -0.45 and -0.80), axial extension, and a growing shear."""
    t = np.linspace(0.0, 1.0, n + 1)[1:]
    maps = []
    for s in t:
        A = np.eye(3)
        A[0, 0] = np.exp(0.35 * s)
        A[1, 1] = np.exp(-1.05 * s)
        A[0, 1] = 0.15 * s
        maps.append(A)
    return maps


def _hencky_voigt(A):
    E = 0.5 * scipy.linalg.logm(A[:, :2].T @ A[:, :2]).real
    return np.array([E[0, 0], E[1, 1], 2 * E[0, 1]])


@pytest.mark.parametrize("rule", ["path", "step"])
@pytest.mark.parametrize("n", [200, 800])
def test_law_matches_reference_driver_through_three_stages(comm, n, rule):
    p = TransitionMediumParameters()
    mesh = one_quad_mesh(comm)
    law = TransitionMedium(mesh, p, stage_rule=rule)
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    law.make_commit(u)
    maps = _path(n)
    stages, stresses = [], []
    for A in maps:
        u.interpolate(lambda x, A=A: (A - np.eye(3)) @ x)
        law.commit()
        s = law.stress_n.x.array.reshape(-1, 3)
        st = law.stage_n.x.array
        if s.size:
            assert np.ptp(s, axis=0).max() < 1e-9  # homogeneous: same at all 4 points
            stresses.append(s[0].copy())
            stages.append(int(st[0]))
    if not stresses:
        return
    stresses = np.array(stresses)
    path = np.array([_hencky_voigt(A) for A in maps])
    ref = drive(path, p).in_plane_stress
    assert set(stages) == {1, 2, 3}
    # Until the first threshold crossing both integrate C1 exactly: identical to round-off.
    first = stages.index(2)
    np.testing.assert_allclose(stresses[: first - 1], ref[: first - 1], rtol=1e-10, atol=1e-10)
    # The subroutine takes the stage of the last converged state (one increment late); the
    # "step" rule does the same, the "path" rule switches stage exactly at the threshold.
    # Either way, at each of the two crossings the two differ over at most one increment:
    # the gap is bounded by sum over crossings of |C_new - C_old|_inf * |increment|_inf.
    C = [p.stiffness(k) for k in (1, 2, 3)]
    dmax = np.abs(np.diff(path, axis=0)).max()
    bound = (np.abs(C[1] - C[0]).sum(axis=1).max() + np.abs(C[2] - C[1]).sum(axis=1).max()) * dmax
    gap = np.abs(stresses - ref).max()
    print(f"n = {n}: gap {gap:.3g} psi, bound {bound:.3g} psi")
    assert gap <= bound * (1 + 1e-9), (gap, bound)
    assert stages[-1] == 3


def test_trial_stress_is_not_committed(comm):
    mesh = one_quad_mesh(comm)
    law = TransitionMedium(mesh)
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    law.make_commit(u)
    u.interpolate(lambda x: np.stack([0.1 * x[0], -0.2 * x[1], 0 * x[0]]))
    before = law.stress_n.x.array.copy()
    law.min_area_ratio()  # evaluates the current state without committing
    np.testing.assert_array_equal(law.stress_n.x.array, before)
    law.commit()
    if law.stress_n.x.array.size:
        assert np.abs(law.stress_n.x.array).max() > 0


def test_snapshot_and_restore_the_history(comm):
    """restore() brings back the converged strain, stress and stage, and the stage moduli
    that the trial stress uses (the explicit solver's step back to a checked state)."""
    p = TransitionMediumParameters()
    mesh = one_quad_mesh(comm)
    law = TransitionMedium(mesh, p, stage_rule="step")
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    law.make_commit(u)
    saved = law.snapshot()
    stress = fem.Function(law.Q3)
    expr = law.expression(law.stress_voigt(u))
    for A in _path(40)[:30]:  # into stage 3 (transverse log strain -0.79 at 30/40)
        u.interpolate(lambda x, A=A: (A - np.eye(3)) @ x)
        law.commit()
    top = law.stage_n.x.array.max() if law.stage_n.x.array.size else 3.0  # one quad: rank 0
    assert comm.allreduce(top, op=MPI.MIN) >= 2
    later = law.snapshot()
    law.restore(saved)
    assert np.all(law.stage_n.x.array == 1.0)
    assert np.all(law.stress_n.x.array == 0.0) and np.all(law.strain_n.x.array == 0.0)
    stress.interpolate(expr)  # stage-1 moduli again: σ = C₁ : E(u)
    strain = fem.Function(law.Q3)
    strain.interpolate(law.expression(law.strain_voigt(u)))
    eps = strain.x.array.reshape(-1, 3)
    E, nu = p.E1, p.nu1
    expected_xx = E / (1 - nu**2) * (eps[:, 0] + nu * eps[:, 1])
    np.testing.assert_allclose(stress.x.array.reshape(-1, 3)[:, 0], expected_xx, rtol=1e-10)
    law.restore(later)
    np.testing.assert_array_equal(law.stage_n.x.array, later.stage)
    np.testing.assert_array_equal(law.stress_n.x.array, later.stress)
    with pytest.raises(ValueError, match="does not fit"):
        law.restore(type(saved)(np.zeros(saved.strain.size + 3), saved.stress, saved.stage))


def _coaxial(a, b):
    """Homogeneous map with Hencky strain diag(a, b): a straight path in strain space."""
    return np.diag([np.exp(a), np.exp(b), 1.0])


@pytest.mark.parametrize("steps", [1, 3, 17])
def test_path_rule_integrates_the_trilinear_law_exactly(comm, steps):
    """The "path" rule's stress after any number of steps along a straight strain path
    equals the closed-form integral of dσ = C(stage(e₂₂)) dE, whatever the step count:
    the step size does not enter (the "step" rule carries a first-order error instead)."""
    p = TransitionMediumParameters()
    mesh = one_quad_mesh(comm)
    law = TransitionMedium(mesh, p, stage_rule="path")
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    law.make_commit(u)
    a, b = 0.3, -1.0  # transverse compaction through both thresholds (-0.45, -0.80)
    for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
        u.interpolate(lambda x, s=s: (_coaxial(a * s, b * s) - np.eye(3)) @ x)
        law.commit()
    # closed form: share of the transverse path 0 → b in each stage
    shares = np.array([-p.eps_stage2, p.eps_stage2 - p.eps_stage3, p.eps_stage3 - b]) / -b
    expected = sum(
        f * p.stiffness(k) @ np.array([a, b, 0.0]) for f, k in zip(shares, (1, 2, 3), strict=True)
    )
    got = law.stress_n.x.array.reshape(-1, 3)
    if got.size:
        np.testing.assert_allclose(got, np.tile(expected, (got.shape[0], 1)), rtol=1e-9, atol=1e-10)
        assert np.all(law.stage_n.x.array == 3)


def test_path_rule_is_continuous_at_the_thresholds(comm):
    """Across a threshold the path rule's stress is continuous in the strain (the
    increment is split at the crossing), so Newton sees no jump."""
    p = TransitionMediumParameters()
    mesh = one_quad_mesh(comm)
    law = TransitionMedium(mesh, p, stage_rule="path")
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    law.make_commit(u)
    sig = fem.Function(law.Q3)
    expr = law.expression(law.stress_voigt(u))
    vals = []
    for b in (p.eps_stage2 + 1e-9, p.eps_stage2 - 1e-9, p.eps_stage3 + 1e-9, p.eps_stage3 - 1e-9):
        u.interpolate(lambda x, b=b: (_coaxial(0.0, b) - np.eye(3)) @ x)
        sig.interpolate(expr)
        vals.append(sig.x.array.reshape(-1, 3)[:1].copy())
    if vals[0].size:
        assert np.abs(vals[0] - vals[1]).max() < 1e-6  # psi; C ~ 200 psi × 2e-9 strain
        assert np.abs(vals[2] - vals[3]).max() < 1e-6
