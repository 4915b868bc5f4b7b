"""Explicit central differences on the sliding-tow system (solver/explicit_sliding.py).

Small meshes: a 2 × 1 in checkerboard of cell 1/4 in (32 + 32 elements) for the mass, the
stable step and free vibrations (the eigenvalue checks on COMM_SELF on each rank); the
bias specimen at cell 2/3 in (288 + 288) for the runs. Serially and under mpiexec -n 2.
"""

import math

import dolfinx.fem as fem
import numpy as np
import pytest
import scipy.linalg
import ufl
from mpi4py import MPI

from dolfinx_preform.geometry import CheckerboardSpec, checkerboard_model, gmsh_session
from dolfinx_preform.materials.tow import TowSection
from dolfinx_preform.materials.transition_medium import TransitionMedium
from dolfinx_preform.mesh import load_preform
from dolfinx_preform.solver.explicit import MEDIUM_DENSITY, S2_GLASS_DENSITY, SmoothRamp
from dolfinx_preform.solver.explicit_sliding import (
    SLIDING_AUTO,
    SlidingCentralDifference,
    SlidingSelectiveMass,
    sliding_lumped_mass,
    sliding_mass_scale,
    sliding_stable_time_step,
    tie_limit,
)
from dolfinx_preform.solver.sliding import SlidingSystem


def _system(comm, length=2.0, width=1.0, cell=0.25):
    with gmsh_session():
        checkerboard_model(CheckerboardSpec(length, width, cell), comm=comm)
        pm = load_preform(None, comm)
    s = SlidingSystem(pm, lambda mesh: TransitionMedium(mesh), TowSection(), mip=False)
    s.set_dirichlet([], [])
    return s


def _dense(A):
    D = A.copy().convert("dense")
    out = D.getDenseArray().copy()
    D.destroy()
    return out


def _largest_frequency(system, mass):
    """ω_max of K φ = ω² M φ, K the sliding system's tangent at rest (COMM_SELF only)."""
    x = system.create_vector()
    system.jacobian(None, x, system.J, system.J)
    K = _dense(system.J)
    ns = system.ns
    if isinstance(mass, SlidingSelectiveMass):
        M = np.zeros_like(K)
        M[:ns, :ns] = np.diag(mass.owned[:ns])
        M[ns:, ns:] = _dense(mass.matrix)
    else:
        M = np.diag(mass.owned)
    return math.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True).max())


def test_lumped_mass_of_both_blocks(comm):
    """Tow dofs carry ρ_f A per unit length, membrane dofs ρ_m t₀ per unit area."""
    s = _system(comm)
    m = sliding_lumped_mass(s)
    area = 2.0 * 1.0
    tow_length = comm.allreduce(float(fem.assemble_scalar(fem.form(1.0 * s.tow.dx))), op=MPI.SUM)
    assert m.medium == pytest.approx(MEDIUM_DENSITY * s.medium.params.thickness * area)
    assert m.tow == pytest.approx(S2_GLASS_DENSITY * s.tow.section.area * tow_length)
    assert m.added == 0.0 and len(m.owned) == s.ns + s.nt


def test_stable_step_bounds_the_largest_frequency():
    """safety 1: critical step <= 2 / ω_max of the assembled sliding system, for the
    physical mass (the tows' axial modes control), the tie-scaled mass with the selective
    tow mass (the tie controls) and with scaled tows. Measured ratios in the comments."""
    comm = MPI.COMM_SELF
    s = _system(comm)
    phys = sliding_lumped_mass(s)
    step = sliding_stable_time_step(s, phys, safety=1.0)
    ratio = step.critical * _largest_frequency(s, phys) / 2
    assert step.controlling == "tows"
    # the segment's axial mode is exact; the tie's sliding stiffness along it (k_s, 1/1000
    # of k_n) adds 3e-7 (measured 1.0000003)
    assert 0.9 < ratio <= 1.0 + 1e-6, ratio
    # the tie alone, a soft tow: its two-mass estimate
    target = SLIDING_AUTO * tie_limit(s, phys)
    scaled = sliding_mass_scale(s, phys, target, safety=1.0)
    sel = SlidingSelectiveMass(s, scaled, target, safety=1.0)
    step = sliding_stable_time_step(s, sel, safety=1.0)
    # scaled to the target (three fixed-point passes on the membrane term: 5e-6 measured)
    assert step.tie == pytest.approx(target, rel=1e-4)
    assert step.tow == pytest.approx(target, rel=1e-9)
    ratio = step.critical * _largest_frequency(s, sel) / 2
    assert 0.8 < ratio <= 1.0, ratio  # measured 0.99999
    assert sel.added_ratio > 0.5  # the membrane nodes weigh about what the tows weigh
    # scaled tows instead of the selective mass: a larger step (half the tie limit ×2)
    big = sliding_mass_scale(s, phys, 2.0 * tie_limit(s, phys), safety=1.0, scale_tows=True)
    step = sliding_stable_time_step(s, big, safety=1.0)
    assert step.critical == pytest.approx(2.0 * tie_limit(s, phys), rel=1e-4)
    ratio = step.critical * _largest_frequency(s, big) / 2
    assert 0.8 < ratio <= 1.0, ratio  # measured 0.99999


def test_free_vibration_conserves_energy(comm):
    """A trellis velocity (stretch along x, shortening along y: no tow strain, no tie
    offset) given to membrane and tows of a free preform, the selective tow mass and the
    tie-scaled membrane at the default target step, the history committed every step:
    K + U constant, U the membrane's, the tows' and the tie's stored energy.

    Measured over 3000 steps: 1.5e-5 (tolerance 1e-4); the staggered invariant 8e-8
    (tolerance 1e-6); U reaches 0.30 K₀; 17 refreshes of the selective mass."""
    s = _system(comm)
    U_forms = [
        fem.form(
            0.5
            * s.medium.params.thickness
            * ufl.dot(s.medium.stress_voigt(s.u), s.medium.strain_voigt(s.u))
            * s.medium.dx
        ),
        fem.form(0.5 * s.tow.EA * s.tow.eps**2 * s.tow.dx),
        fem.form(s.tie_energy),
    ]

    def U():
        return comm.allreduce(sum(fem.assemble_scalar(f) for f in U_forms))

    phys = sliding_lumped_mass(s)
    target = SLIDING_AUTO * 0.9 * tie_limit(s, phys)
    mass = SlidingSelectiveMass(s, sliding_mass_scale(s, phys, target), target)
    dt = sliding_stable_time_step(s, mass).dt
    assert dt == pytest.approx(target, rel=1e-4)

    def trellis(V):
        n = V.dofmap.index_map.size_local
        X = V.tabulate_dof_coordinates()[:n]
        v = np.zeros((n, 3))
        v[:, 0], v[:, 1] = 1e-2 * (X[:, 0] - 1.0), -1e-2 * (X[:, 1] - 0.5)
        return v.ravel()

    v0 = np.concatenate([trellis(s.Vs), trellis(s.Vt)])
    integ = SlidingCentralDifference(s, mass, SmoothRamp(0.0, 1.0))
    integ.start(0.0, v0=v0)
    E0 = integ.energies().kinetic
    H0 = integ.staggered_kinetic_energy(dt) + U()
    err = err_staggered = 0.0
    for k in range(3000):
        integ.step(dt)
        if k % 100 == 99:
            e, u = integ.energies(), U()
            err = max(err, abs(e.kinetic + u - E0) / E0)
            err_staggered = max(
                err_staggered, abs(integ.staggered_kinetic_energy(dt) + u - H0) / H0
            )
            assert e.internal == pytest.approx(u, rel=1e-6, abs=1e-9 * E0)
    assert u > 0.01 * E0  # the motion did load the membrane
    assert err < 1e-4, err
    assert err_staggered < 1e-6, err_staggered
    assert mass.updates > 0  # the selective mass followed the tows' rotation
    integ.destroy()
