"""The explicit reference solver (solver/explicit.py) and the explicit bias-extension case.

Small meshes: a 2 × 1 in checkerboard of cell 1/4 in (32 + 32 elements) for the mass, the
time step and free vibrations; the bias specimen at cell 2/3 in (288 + 288) for the runs.
Serially and under ``mpiexec -n 2`` (the eigenvalue checks run on COMM_SELF on each rank).
"""

import math

import dolfinx.fem as fem
import numpy as np
import pytest
import scipy.linalg
import ufl
from mpi4py import MPI

from dolfinx_preform.cases.bias_extension import BiasExtension
from dolfinx_preform.cases.bias_extension_explicit import (
    EXPLICIT_HISTORY_COLUMNS,
    ExplicitBiasExtension,
)
from dolfinx_preform.config import load_case
from dolfinx_preform.exceptions import InputError
from dolfinx_preform.geometry import CheckerboardSpec, checkerboard_model, gmsh_session
from dolfinx_preform.materials.reference import TransitionMediumParameters
from dolfinx_preform.materials.tow import TowSection
from dolfinx_preform.materials.transition_medium import TransitionMedium
from dolfinx_preform.mesh import load_preform
from dolfinx_preform.solver.explicit import (
    MEDIUM_DENSITY,
    S2_GLASS_DENSITY,
    CentralDifference,
    Densities,
    SelectiveMass,
    SmoothRamp,
    compression_factor,
    lumped_mass,
    mass_scale,
    membrane_wave_modulus,
    smooth_step,
    stable_time_step,
)
from dolfinx_preform.solver.system import CoupledSystem, Dirichlet

CELL_2_3 = "0.6666666666666666"


def _case(**sets):
    return load_case("bias-extension", overrides=[f"{k}={v}" for k, v in sets.items()])


def _system(comm, params=None, tow_E=10.0e6, length=2.0, width=1.0, cell=0.25):
    with gmsh_session():
        checkerboard_model(CheckerboardSpec(length, width, cell), comm=comm)
        pm = load_preform(None, comm)
    return CoupledSystem(
        pm, lambda mesh: TransitionMedium(mesh, params), TowSection(E=tow_E), mip=False
    )


def _only_z_fixed(system):
    V = system.Vs
    n = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
    z = 3 * np.arange(n, dtype=np.int32) + 2
    system.set_dirichlet([Dirichlet(z, np.zeros(n), np.zeros(n))])


# --- data, ramp -----------------------------------------------------------------------------


def test_material_data_and_smooth_ramp():
    # S-2 glass 2.46 g/cm³ = 0.0889 lbm/in³; lbm -> lbf·s²/in: / 386.09 in/s²
    assert S2_GLASS_DENSITY == pytest.approx(2.46 / 453.59237 * 16.387064 / 386.09, rel=1e-3)
    assert S2_GLASS_DENSITY == pytest.approx(2.3026e-4, rel=1e-4)
    assert MEDIUM_DENSITY == pytest.approx(0.01 * S2_GLASS_DENSITY)
    with pytest.raises(InputError, match=r"densities\.medium"):
        Densities(medium=-1.0)
    s, ds, dds = smooth_step(np.array([0.0, 1.0]))
    np.testing.assert_allclose(s, [0, 1])
    np.testing.assert_allclose(ds, [0, 0], atol=1e-15)
    np.testing.assert_allclose(dds, [0, 0], atol=1e-15)
    ramp = SmoothRamp(end=0.05, duration=0.2)
    t, h = 0.07, 1e-6
    _, dlam, ddlam = ramp(t)
    assert dlam == pytest.approx((ramp(t + h)[0] - ramp(t - h)[0]) / (2 * h), rel=1e-7)
    assert ddlam == pytest.approx((ramp(t + h)[1] - ramp(t - h)[1]) / (2 * h), rel=1e-6)
    for level in (0.001, 0.025, 0.05):
        assert ramp(ramp.time_at(level))[0] == pytest.approx(level, rel=1e-12)
    with pytest.raises(InputError, match="loading_time"):
        SmoothRamp(0.05, 0.0)


# --- mass ---------------------------------------------------------------------------------


def test_lumped_mass_sums_to_the_total_mass(comm):
    system = _system(comm)
    mass = lumped_mass(system)
    # 2 × 1 in, cell 1/4: 32 trusses of length √2/4 in (A = π/4 · 0.21 · 0.016 in²) and
    # 2 in² of medium (t = 0.016 in), per direction
    tows = S2_GLASS_DENSITY * math.pi / 4 * 0.21 * 0.016 * 32 * math.sqrt(2) / 4
    medium = MEDIUM_DENSITY * 0.016 * 2.0
    assert mass.tow == pytest.approx(tows, rel=1e-12)
    assert mass.medium == pytest.approx(medium, rel=1e-12)
    m = mass.owned.reshape(-1, 3)
    for c in range(3):
        assert comm.allreduce(m[:, c].sum()) == pytest.approx(tows + medium, rel=1e-12)
    # mass scaling to 10 × the tows' step: every segment 100 × heavier, the medium alone
    dt0 = stable_time_step(system, mass)
    scaled = mass_scale(system, mass, 10 * dt0.dt)
    assert scaled.added == pytest.approx(99 * tows, rel=1e-9)
    assert scaled.added_ratio == pytest.approx(99 * tows / (tows + medium), rel=1e-9)
    total = comm.allreduce(scaled.owned[0::3].sum())
    assert total == pytest.approx(scaled.total, rel=1e-12)
    assert stable_time_step(system, scaled).dt == pytest.approx(10 * dt0.dt, rel=1e-9)
    # the selective mass adds nothing to a translation: M · 1 = the lumped mass
    sms = SelectiveMass(system, mass, 20 * dt0.dt)
    one = sms.matrix.createVecRight()
    one.set(1.0)
    row_sums = sms.matrix.createVecLeft()
    sms.matrix.mult(one, row_sums)
    np.testing.assert_allclose(row_sums.array, mass.owned, rtol=1e-10, atol=1e-20)
    assert sms.relative_factor == pytest.approx(400.0, rel=1e-9)


# --- the stable time step -------------------------------------------------------------------


def test_stable_time_step_by_hand(comm):
    system = _system(comm)
    mass = lumped_mass(system)
    step = stable_time_step(system, mass, safety=0.9)
    # tows: dt = L / √(E / ρ) with L = √2 / 4 in, E = 1e7 psi, ρ = 2.3026e-4 lbf·s²/in⁴:
    # c = 2.0840e5 in/s, dt = 1.6965e-6 s
    assert step.tow == pytest.approx(1.6965e-6, rel=1e-4)
    assert step.tow == pytest.approx(math.sqrt(2) / 4 / math.sqrt(1e7 / S2_GLASS_DENSITY))
    # membrane: ℓ = A / longest side = 1/4 in; the lightest node is a corner on no tow
    # (medium only, areal mass ρ_m t): dt = ℓ √(ρ_m t / (D_max t)), D_max = 190 / 0.91 psi
    D = membrane_wave_modulus(TransitionMediumParameters())
    assert D == pytest.approx(190.0 / (1 - 0.3**2))
    assert step.membrane == pytest.approx(0.25 * math.sqrt(MEDIUM_DENSITY / D), rel=1e-12)
    assert step.controlling == "tows"
    assert step.dt == pytest.approx(0.9 * step.tow)
    with pytest.raises(InputError, match="safety"):
        stable_time_step(system, mass, safety=1.5)


def _dense(A):
    """A PETSc matrix as a numpy array that owns its data (the array getDenseArray gives
    is a view into the dense Mat and dangles once that is freed: garbage on petsc4py
    3.22)."""
    D = A.copy().convert("dense")
    out = D.getDenseArray().copy()
    D.destroy()
    return out


def _largest_frequency(system, mass, x=None):
    """ω_max of K φ = ω² M φ, K the tangent at x (the in-plane dofs; COMM_SELF only)."""
    if x is None:
        x = system.u.x.petsc_vec.duplicate()
        x.set(0.0)
    system.jacobian(None, x, system.J, system.J)
    K = _dense(system.J)
    keep = np.arange(K.shape[0]) % 3 != 2  # no stiffness out of plane
    K = K[np.ix_(keep, keep)]
    if isinstance(mass, SelectiveMass):
        M = _dense(mass.matrix)[np.ix_(keep, keep)]
    else:
        M = np.diag(mass.owned[keep])
    return math.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True).max())


def test_stable_time_step_bounds_the_largest_frequency():
    """dt_critical <= 2 / ω_max for the assembled system (no constraint, so the largest
    frequency is the highest there is). Measured ratios in the comments."""
    comm = MPI.COMM_SELF
    system = _system(comm)
    mass = lumped_mass(system)
    step = stable_time_step(system, mass, safety=1.0)
    ratio = step.critical * _largest_frequency(system, mass) / 2
    assert 0.95 < ratio <= 1.0  # the tows' chains: 0.995
    sms = SelectiveMass(system, mass, 20 * 0.9 * step.tow)  # their step × 20
    ratio = stable_time_step(system, sms, safety=1.0).tow * _largest_frequency(system, sms) / 2
    assert 0.95 < ratio <= 1.0 + 1e-9  # 1.000: the segment's axial mode is exact
    # the membrane alone (soft tows), all stages alike, the plane-stress modulus or G
    # largest; A / longest side; measured 0.76, 0.96, 0.68
    for E, nu, G in ((190.0, 0.3, 60.0), (190.0, 0.45, 190.0), (190.0, -0.5, 10.0)):
        p = TransitionMediumParameters(E1=E, E2=E, E3=E, nu1=nu, nu2=nu, nu3=nu, G=G)
        soft = _system(comm, params=p, tow_E=1.0)
        m = lumped_mass(soft)
        ratio = stable_time_step(soft, m, safety=1.0).membrane * _largest_frequency(soft, m) / 2
        assert 0.5 < ratio < 1.0, (E, nu, G)
    # compressed and sheared states: the current-state estimate stays below (0.60-0.73)
    p = TransitionMediumParameters(E1=190, E2=190, E3=190, nu1=0.3, nu2=0.3, nu3=0.3)
    soft = _system(comm, params=p, tow_E=1.0)
    m = lumped_mass(soft)
    n = soft.Vs.dofmap.index_map.size_local
    X = soft.Vs.tabulate_dof_coordinates()[:n]
    for field in ([0 * X[:, 0], -0.5 * X[:, 1]], [0.6 * X[:, 1], 0 * X[:, 1]]):
        x = soft.u.x.petsc_vec.duplicate()
        x.array[:] = np.stack([*field, 0 * X[:, 0]], axis=1).ravel()
        x.copy(soft.u.x.petsc_vec)
        soft.u.x.scatter_forward()
        est = stable_time_step(soft, m, safety=1.0, current=True).membrane
        assert 0.5 < est * _largest_frequency(soft, m, x) / 2 < 1.0
    assert compression_factor(1.0) == 1.0
    assert compression_factor(0.5) == pytest.approx((1 + math.log(2)) / 0.25)
    assert compression_factor(2.0) == 1.0


# --- free vibration ---------------------------------------------------------------------------


def _strain_energy(system):
    """U = ∫ t₀ ½ σ·E dA + ∫ ½ EA ε² dL: the stored energy while the medium stays in stage 1
    (σ = C E: the history law is then path-independent)."""
    med, tow = system.medium, system.tow
    sig, eps = med.stress_voigt(system.u), med.strain_voigt(system.u)
    forms = [
        fem.form(0.5 * med.params.thickness * ufl.dot(sig, eps) * med.dx),
        fem.form(0.5 * tow.EA * tow.eps**2 * tow.dx),
    ]
    comm = system.Vs.mesh.comm
    return lambda: comm.allreduce(sum(fem.assemble_scalar(f) for f in forms))


@pytest.mark.parametrize("selective", [False, True])
def test_free_vibration_conserves_energy(comm, selective):
    """A trellis velocity (stretch along x, shortening along y: no tow strain) on a free
    preform (only z held) with the history committed every step: K + U + D constant.

    Measured over 3000 steps: lumped 1e-7 (1.4e-7 damped), selective at 13 × the step
    2e-5 (1.4e-5 damped), against the tolerance 1e-4; the leapfrog's own invariant
    (staggered kinetic energy) to 1e-8.
    """
    system = _system(comm)
    _only_z_fixed(system)
    U = _strain_energy(system)
    mass = lumped_mass(system)
    dt = stable_time_step(system, mass).dt
    if selective:
        mass = SelectiveMass(system, mass, 2e-5)
        dt = 2e-5
    n = system.n_owned // 3
    X = system.Vs.tabulate_dof_coordinates()[:n]
    v0 = np.zeros((n, 3))
    v0[:, 0], v0[:, 1] = 1e-2 * (X[:, 0] - 1.0), -1e-2 * (X[:, 1] - 0.5)
    for damping in (0.0, 500.0 if not selective else 50.0):
        med = system.medium
        med.strain_n.x.array[:] = 0.0
        med.stress_n.x.array[:] = 0.0
        integ = CentralDifference(system, mass, SmoothRamp(0.0, 1.0), damping=damping)
        integ.start(0.0, v0=v0.ravel())
        E0 = integ.energies().kinetic
        H0 = integ.staggered_kinetic_energy(dt) + U()
        err, err_staggered = 0.0, 0.0
        for k in range(3000):
            integ.step(dt)
            if k % 100 == 99:
                e = integ.energies()
                u = U()
                err = max(err, abs(e.kinetic + u + e.damping - E0) / E0)
                if damping == 0.0:
                    h = integ.staggered_kinetic_energy(dt) + u
                    err_staggered = max(err_staggered, abs(h - H0) / H0)
                # the work of the internal forces is the stored energy
                assert e.internal == pytest.approx(u, rel=1e-6, abs=1e-9 * E0)
                assert e.external == 0.0
        assert err < 1e-4
        assert err_staggered < 1e-6
        e = integ.energies()
        assert e.balance_error < 1e-4
        if damping > 0.0:
            assert e.damping > 0.5 * E0  # most of it dissipated
        integ.destroy()


@pytest.mark.parametrize("selective", [False, True])
def test_damped_run_with_moving_clamps_balances_its_energy(comm, selective):
    """The 2 × 1 in strip pulled by its right edge (left edge held) over a smooth ramp of
    0.02 in, damped (α = 50 1/s): W_ext = W_int + ΔK + D. The damping force is α (M v) on
    the free rows, the clamps' velocity included; for the selective mass damping only the
    free dofs' own velocity (α M_ff v_f, the code before) left 0.21 of the work out of
    the balance. Measured now: 1.8e-7 lumped, 9.4e-7 selective; the undamped runs 2e-7
    and 9.6e-7 (the scheme's O(dt²))."""
    system = _system(comm)
    V = system.Vs
    n = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
    X = V.tabulate_dof_coordinates()[:n]
    left, right = np.flatnonzero(X[:, 0] < 1e-9), np.flatnonzero(X[:, 0] > 2.0 - 1e-9)
    dofs = np.concatenate([3 * b + c for b in (left, right) for c in range(3)])
    rate = np.zeros(len(dofs))
    rate[3 * len(left) : 3 * len(left) + len(right)] = 1.0  # u_x of the right edge
    system.set_dirichlet([Dirichlet(dofs.astype(np.int32), np.zeros(len(dofs)), rate)])
    mass = lumped_mass(system)
    dt = stable_time_step(system, mass).dt
    if selective:
        mass = SelectiveMass(system, mass, 2e-5)
        dt = 2e-5
    integ = CentralDifference(system, mass, SmoothRamp(0.02, 3000 * dt), damping=50.0)
    integ.start(0.0)
    for _ in range(3000):
        integ.step(dt)
    e = integ.energies()
    assert e.external > 0.0 and e.damping > 0.0
    assert e.damping < 0.5 * e.external  # measured 0.15 lumped, 0.018 selective
    assert e.balance_error < 1e-5, e
    integ.destroy()


def test_selective_mass_refreshes_are_booked_in_the_energy_balance(comm):
    """A free strip spun about its centre (ω = 6 rad/s, about 20° over the run): its tows
    turn, and each refresh of the selective mass re-aims the added mass and changes
    ½ vᵀ M v without work. The balance books those jumps as R (Energies.refresh):
    W_ext = W_int + ΔK + D − R. Without R the gap is the size of R (the drape reference's
    1.1 % before it was booked); with it the balance is the scheme's. Measured: R =
    −4.3 % of the initial kinetic energy, the unbooked gap 4.3 %, the balance with R
    below 1e-4."""
    system = _system(comm)
    mass = SelectiveMass(system, lumped_mass(system), 2e-5)
    n = system.n_owned // 3
    X = system.Vs.tabulate_dof_coordinates()[:n]
    v0 = np.zeros((n, 3))
    v0[:, 0], v0[:, 1] = -6.0 * (X[:, 1] - 0.5), 6.0 * (X[:, 0] - 1.0)
    integ = CentralDifference(system, mass, SmoothRamp(0.0, 1.0), refresh_every=5)
    integ.start(0.0, v0=v0.ravel())
    for _ in range(3000):
        integ.step(2e-5)
    e = integ.energies()
    unbooked = abs(e.external - e.internal - (e.kinetic - e.initial_kinetic) - e.damping)
    assert abs(e.refresh) > 1e-3 * e.initial_kinetic  # the refreshes did change K
    assert e.balance_error < 1e-4, e
    assert unbooked > 10 * e.balance_error * e.initial_kinetic
    integ.destroy()


# --- the explicit bias-extension case -------------------------------------------------------


def test_history_rows_and_columns(comm):
    case = _case(**{"mesh.cell": CELL_2_3, "loading.max_elongation": 0.012})
    run = ExplicitBiasExtension(case, comm, loading_time=0.05, selective_mass=2e-4)
    seen = []
    out = run.run(on_step=lambda row, level: seen.append((row["elongation"], level)))
    assert out.status == "completed"
    e = [r["elongation"] for r in out.history]
    np.testing.assert_allclose(e, [0.005, 0.01, 0.012], rtol=1e-12)
    assert [lv for _, lv in seen] == [False, False, True]  # max_elongation is a level
    for r in out.history:
        assert list(r) == EXPLICIT_HISTORY_COLUMNS
        assert r["newton_iterations"] == 0 and r["attempts"] == 1
    assert out.history[-1]["time"] == 0.05
    assert out.steps == out.history[-1]["step"]
    assert math.ceil(0.05 / 2e-4) <= out.steps <= math.ceil(0.05 / 2e-4) + 2  # landings
    with pytest.raises(InputError, match="check_every"):
        ExplicitBiasExtension(case, comm, commit_every=3, check_every=10)
    with pytest.raises(InputError, match="damping"):
        ExplicitBiasExtension(case, comm, damping=-1.0)


def test_quasi_static_run_matches_the_implicit_solver(comm):
    """Cell 2/3 to 5 % elongation, loading time 1.5 s, selective mass at a 2e-4 s step
    (7500 steps). Measured: end force 0.202210 lbf explicit vs 0.202211 implicit (5e-6),
    centre half angle equal to 1e-4°, K / W_int at most 4.7 % after the first 10 % of
    the loading time (0.3 % after 1 % elongation), energy balance 2e-7.

    Tolerance 0.5 % on the force: both solve the same discrete static problem at the
    end (the ramp ends at rest); what is left is the dynamic residue of a 1.5 s ramp
    (the lowest in-plane mode of the specimen is near 90 rad/s) and the implicit run's
    Newton tolerance. The external work at the clamps must equal ∫ F dd of the implicit
    force history (trapezoid over its 5 steps: 1 %).
    """
    case = _case(**{"mesh.cell": CELL_2_3, "loading.max_elongation": 0.05})
    out = ExplicitBiasExtension(case, comm, loading_time=1.5, selective_mass=2e-4).run()
    ref = BiasExtension(case, comm).run()
    assert out.status == ref.status == "completed"
    end, ref_end = out.history[-1], ref.history[-1]
    assert end["elongation"] == pytest.approx(0.05, rel=1e-12)
    assert end["force"] == pytest.approx(ref_end["force"], rel=5e-3)
    assert end["center_half_angle"] == pytest.approx(ref_end["center_half_angle"], abs=0.01)
    assert end["max_sliding"] == pytest.approx(ref_end["max_sliding"], rel=1e-2)
    assert out.max_kinetic_ratio < 0.05
    assert out.max_balance_error < 1e-4
    d = np.array([0.0, *(r["displacement"] for r in ref.history)])
    f = np.array([0.0, *(r["force"] for r in ref.history)])
    work = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(d)))
    assert end["external_work"] == pytest.approx(work, rel=1e-2)
    assert end["internal_energy"] == pytest.approx(end["external_work"], rel=1e-5)


@pytest.mark.parametrize("rule", ["path", "step"])
def test_commit_frequency_matters_only_through_stage_switches(comm, rule):
    """In stage 1 the history law is linear in the Hencky strain: the history does not
    depend on commit_every but for round-off (measured 2e-8 relative: σₙ and Eₙ are
    re-evaluated at every commit). With stage switches in the run (thresholds lowered to
    -0.02 / -0.05), under ``solver.stage_rule = "step"`` a commit every N steps delays a
    switch by up to N steps: measured (cell 2/3 to 3 %, 2e-4 s steps, 0.3 s) the largest
    force difference against commit_every = 1 is 0.9 % for N = 5 and 4.5 % for N = 25,
    first order in N. The "path" rule switches at the threshold whatever the commits:
    measured 0.05 % for N = 5 and 0.03 % for N = 25 (the strain path between commits is
    not quite straight)."""
    sets = {"mesh.cell": CELL_2_3, "loading.max_elongation": 0.02, "solver.stage_rule": rule}

    def forces(every, **more):
        run = ExplicitBiasExtension(
            _case(**sets, **more),
            comm,
            loading_time=0.2,
            selective_mass=2e-4,
            commit_every=every,
            check_every=25 * every,
        )
        out = run.run()
        assert out.status == "completed"
        return np.array([r["force"] for r in out.history]), out.history[-1]["max_stage"]

    f1, stage = forces(1)
    f10, _ = forces(10)
    assert stage == 1.0
    np.testing.assert_allclose(f10, f1, rtol=1e-6)
    sets["loading.max_elongation"] = 0.03
    low = {"medium.eps_stage2": -0.02, "medium.eps_stage3": -0.05}
    g1, stage = forces(1, **low)
    g5, _ = forces(5, **low)
    g25, _ = forces(25, **low)
    assert stage == 3.0
    d5, d25 = (np.max(np.abs(g - g1) / np.abs(g1)) for g in (g5, g25))
    if rule == "step":
        assert d5 < 0.02 and d25 < 0.08
        assert 3.0 < d25 / d5 < 7.0  # first order in the lag
    else:
        assert d5 < 2e-3 and d25 < 2e-3  # no lag: a tenth of the step rule's N = 5 gap


def test_mass_scaling_is_a_change_of_time_scale(comm):
    """On the uniform checkerboard (medium density 0) scaling the mass by s is the same as
    stretching the time by √s: equal histories at equal fractions of the loading time."""
    case = _case(**{"mesh.cell": CELL_2_3, "loading.max_elongation": 0.005})
    dens = Densities(medium=0.0)
    plain = ExplicitBiasExtension(case, comm, loading_time=0.004, densities=dens)
    dt0 = plain.dt
    scaled = ExplicitBiasExtension(
        case, comm, loading_time=0.004 * 5.0, mass_scaling=5.0 * dt0, densities=dens
    )
    assert scaled.mass.added_ratio == pytest.approx(24.0, rel=1e-9)
    assert scaled.dt == pytest.approx(5.0 * dt0, rel=1e-12)
    a, b = plain.run(), scaled.run()
    assert a.steps == b.steps
    for col in ("force", "center_half_angle", "max_sliding", "internal_energy"):
        x = np.array([r[col] for r in a.history])
        y = np.array([r[col] for r in b.history])
        np.testing.assert_allclose(y, x, rtol=1e-7, err_msg=col)
    ka = np.array([r["kinetic_energy"] for r in a.history])
    kb = np.array([r["kinetic_energy"] for r in b.history])
    np.testing.assert_allclose(kb, ka, rtol=1e-6)


def test_kinematic_limit(comm):
    """Pulled towards 25 % the run stops at the first non-convex quad (measured at cell 2/3:
    24.7 %, implicit 25.0 %), restores the last checked state and writes it as a row; the
    step shrinks on the way (compressed quads stiffen)."""
    case = _case(**{"mesh.cell": CELL_2_3, "loading.max_elongation": 0.25})
    out = ExplicitBiasExtension(case, comm, loading_time=1.0, selective_mass=2e-4).run()
    assert out.status == "limit"
    assert "non-convex" in out.reason
    assert 0.22 < out.final_elongation < 0.25
    assert out.history[-1]["elongation"] == pytest.approx(out.final_elongation, rel=1e-12)
    assert all(r["min_jacobian"] > 0 for r in out.history)
    assert out.min_dt < out.dt
    assert out.history[-1]["max_stage"] == 3.0
    # the selective mass followed the tows' rotation (13° and more): stable while
    # √(1 + lag) < 1 / 0.9; measured 0.04
    assert 0.0 < out.selective_lag < 0.2


def test_non_finite_state_fails(comm):
    case = _case(**{"mesh.cell": CELL_2_3, "loading.max_elongation": 0.01})
    run = ExplicitBiasExtension(case, comm, loading_time=0.5, check_every=100)
    run.dt *= 100.0  # far beyond the stable step: grows ~3e4 times a step
    out = run.run()
    assert out.status == "failed"
    assert "non-finite" in out.reason
    assert out.history == []


def test_serial_and_parallel_histories_agree():
    """The same history on COMM_SELF and on COMM_WORLD, lumped and selective mass.

    Measured under mpiexec -n 2: angle, Jacobian, sliding and the energies agree to
    1e-12 relative or better (1500-2500 steps). The clamp force agrees to 1e-9 (lumped)
    and 4e-8 (selective): it is a sum of tow forces EA·ε with ε ~ 1e-7 in these nearly
    inextensible tows, so the round-off of the partition-dependent summation order,
    1e-16 in ε, is 1e-9 of the force per evaluation, and it accumulates in the undamped
    axial modes of the tows (more so through the Cholesky solve of the selective mass,
    condition number ~2400). Tolerances: 1e-8 relative, 1e-6 for the force.
    """
    sets = {"mesh.cell": CELL_2_3, "loading.max_elongation": 0.01}
    cols = {
        "force": 1e-6,
        "center_half_angle": 1e-8,
        "min_jacobian": 1e-8,
        "max_sliding": 1e-8,
        "kinetic_energy": 1e-8,
        "internal_energy": 1e-8,
        "external_work": 1e-8,
    }
    for kwargs in ({"loading_time": 0.01}, {"loading_time": 0.3, "selective_mass": 2e-4}):
        runs = {}
        for name, comm in (("self", MPI.COMM_SELF), ("world", MPI.COMM_WORLD)):
            runs[name] = ExplicitBiasExtension(_case(**sets), comm, **kwargs).run()
        a, b = runs["self"], runs["world"]
        assert a.status == b.status == "completed"
        assert a.steps == b.steps
        assert [r["step"] for r in a.history] == [r["step"] for r in b.history]
        for col, rtol in cols.items():
            x = np.array([r[col] for r in a.history])
            y = np.array([r[col] for r in b.history])
            np.testing.assert_allclose(y, x, rtol=rtol, atol=1e-14, err_msg=col)
