"""Nodal terms of the coupled system: penalty contact, friction, inertia, point springs."""

from types import SimpleNamespace

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.geometry import CheckerboardSpec, checkerboard_model, gmsh_session
from dolfinx_preform.materials.tow import TowSection
from dolfinx_preform.materials.transition_medium import TransitionMedium
from dolfinx_preform.mesh import load_preform
from dolfinx_preform.solver.nodal import (
    BackwardEulerInertia,
    NodalSpace,
    PairPenalty,
    PenaltyContact,
    PointSpring,
)
from dolfinx_preform.solver.system import CoupledSystem
from dolfinx_preform.tools import HolderPlate, Plane, Sphere

from ..conftest import taylor_rates


def _system(comm, ratio=1.0, length=2.0, width=2.0, cell=0.25):
    with gmsh_session():
        checkerboard_model(CheckerboardSpec(length, width, cell), comm=comm)
        pm = load_preform(None, comm)
    return CoupledSystem(pm, TransitionMedium, TowSection(), mip=False, tow_compression_ratio=ratio)


def test_tributary_areas_sum_to_the_blank_area(comm):
    system = _system(comm, length=2.0, width=1.5)
    nodes = NodalSpace(system.Vs)
    assert comm.allreduce(nodes.area.sum()) == pytest.approx(3.0, rel=1e-12)  # 2 × 1.5 in²
    assert (nodes.area > 0).all()


def test_tangent_with_contact_inertia_and_springs_is_consistent(comm):
    """Taylor test of F = F_s + PᵀF_t + nodal terms in a state pressed onto a sphere and
    under a holder plate, with tension-only tows (exact tangent, MIP off)."""
    system = _system(comm, ratio=0.0)
    nodes = NodalSpace(system.Vs)
    punch = Sphere(1.0, (1.0, 1.0, -1.0))
    holder = HolderPlate(0.6, 3.0, side=1, edge_radius=0.1, center=(1.0, 1.0))
    contact = PenaltyContact(nodes, [punch, holder], penalty=1e3, friction=0.3)
    m = np.full(3 * system.Vs.dofmap.index_map.size_local, 1e-3)
    inertia = BackwardEulerInertia(nodes, m)
    inertia.start_step(0.1)
    spring = PointSpring(nodes, np.arange(min(2, nodes.n_owned)), (1.0, -1.0, 0.0), 10.0)
    system.nodal_terms = [contact, inertia, spring]
    X = nodes.X
    x = system.create_vector()
    r2 = ((X[:, :2] - 1.0) ** 2).sum(axis=1)
    u = np.column_stack(
        [0.02 * np.sin(3 * X[:, 1]), -0.03 * X[:, 0] * X[:, 1], 0.3 * np.exp(-2 * r2) - 0.01]
    )
    x.array[:] = u.ravel()
    system._load = 0.25  # punch centre at z = −0.75: the cap penetrates the blank
    assert contact.max_penetration(x.array_r, 0.25) > 1e-3
    d = x.duplicate()
    d.array[:] = np.random.default_rng(comm.rank).standard_normal(d.array.size) * 1e-3
    rem, rates = taylor_rates(system, x, d, steps=(1e-3, 1e-4, 1e-5))
    assert min(rates) > 1.9, (rem, rates)


def _pair_term(comm, system):
    """Node pairs over the whole blank (partners on other ranks too; a = b included),
    tied by the mirror about x + y = const."""
    nodes = NodalSpace(system.Vs)
    n = comm.allreduce(nodes.n_owned)
    a = np.arange(0, n, 3)
    pairs = np.stack([a, n - 1 - a], axis=1)
    pairs = np.concatenate([pairs, [[n // 2, n // 2]]])
    M = np.array([[0.0, -1, 0], [-1, 0, 0], [0, 0, 1]])
    return PairPenalty(nodes, pairs, np.broadcast_to(M, (len(pairs), 3, 3)), 100.0)


def test_pair_penalty_is_the_gradient_of_its_energy_and_its_tangent_is_exact(comm):
    """The tie ½ k Σ |u_a − M u_b|²: its residual is the energy's gradient (central
    differences of the energy, which is quadratic, so exact to rounding) and the whole
    system's tangent with it passes the Taylor test (a wrong off-diagonal block would
    give rate 1)."""
    system = _system(comm)
    tie = _pair_term(comm, system)
    system.nodal_terms = [tie]
    rng = np.random.default_rng(7 + comm.rank)
    x = system.create_vector()
    x.array[:] = 1e-2 * rng.standard_normal(x.array.size)
    x.ghostUpdate()
    d = x.duplicate()
    d.array[:] = 1e-3 * rng.standard_normal(d.array.size)
    d.ghostUpdate()

    def energy(v):
        return 0.5 * tie.k * float((tie.violation(v.array_r) ** 2).sum())

    F = np.zeros(x.array.size)
    tie.add_residual(x.array_r, F, 0.0)
    n3 = 3 * tie.nodes.n_owned
    dF = comm.allreduce(float(F[:n3] @ d.array_r[:n3]))
    e = 1e-3
    xp, xm = x.copy(), x.copy()
    xp.axpy(e, d)
    xm.axpy(-e, d)
    assert (energy(xp) - energy(xm)) / (2 * e) == pytest.approx(dF, rel=1e-8)
    assert abs(dF) > 0  # the pairs are violated
    rem, rates = taylor_rates(system, x, d, steps=(1e-1, 1e-2, 1e-3))
    assert min(rates) > 1.9, (rem, rates)


def test_tension_only_tows_carry_no_compression(comm):
    """A uniform in-plane shrink compresses every tow: with compression ratio 0 the tows'
    share of the residual vanishes; a uniform stretch is carried as with full tows, less
    the C¹ ramp's bias: N = EA (ε − δ/2) against EA ε, δ = 1e-5, ε ≈ 1e-2 → 5e-4."""
    soft, full = _system(comm, ratio=0.0), _system(comm, ratio=1.0)
    for factor, same in ((-0.01, False), (0.01, True)):
        out = []
        for system in (soft, full):
            x = system.create_vector()
            n = system.Vs.dofmap.index_map.size_local
            X = system.Vs.tabulate_dof_coordinates()[:n]
            x.array[:] = np.column_stack([factor * X[:, 0], factor * X[:, 1], 0 * X[:, 0]]).ravel()
            F = x.duplicate()
            system.assemble_unconstrained_residual(x, F)
            out.append(system.Ft.norm())
        if same:
            assert out[0] == pytest.approx(out[1], rel=1e-3) and out[0] > 1.0
        else:
            assert out[0] == 0.0 and out[1] > 1.0


def _block(n=3, h=0.1):
    """A free-standing n × n block of nodes (no mesh): the 'sliding block'."""
    g = np.arange(n) * h
    X = np.array([[a, b, 0.0] for a in g for b in g])
    return SimpleNamespace(
        X=X,
        area=np.full(len(X), h * h),
        n_owned=len(X),
        global_nodes=np.arange(len(X)),
        V=SimpleNamespace(mesh=SimpleNamespace(comm=MPI.COMM_SELF)),
        positions=lambda u: X + u[: 3 * len(X)].reshape(-1, 3),
    )


@pytest.mark.parametrize("mu", [0.0, 0.2, 0.5])
def test_sliding_block_friction_force_is_coulomb(mu):
    """A block pressed 1e-3 in into a plane and dragged 0.05 in along x in 0.01 s
    (5 in/s ≫ v_ε = 1e-2 in/s): the tangential force is μ times the normal force,
    opposing the slip."""
    block = _block()
    k, pen, v_eps = 1e3, 1e-3, 1e-2
    contact = PenaltyContact(
        block, [Plane((0, 0, 0))], k, friction=mu, slip_rate_regularisation=v_eps
    )
    u0 = np.zeros(3 * len(block.X))
    u0[2::3] = -pen
    contact.start_step(u0, 0.01)
    u = u0.copy()
    u[0::3] += 0.05
    f, _K = contact.forces(u, 0.0)
    normal = k * block.area.sum() * pen  # lbf: p = k ⟨−g⟩ over the block's area
    # residual shares (internal forces): the plane pushes the block out (+z), so −normal;
    # friction drags it back (−x), so +μ N
    assert f[:, 2].sum() == pytest.approx(-normal, rel=1e-12)
    drag = f[:, 0].sum()
    # slip rate 5 in/s against v_ε = 1e-2 in/s: t = ṡ/√(ṡ² + v_ε²) = 1 − 2e-6
    assert drag == pytest.approx(mu * normal, rel=1e-5)
    assert abs(f[:, 1]).max() < 1e-14


@pytest.mark.parametrize("speed", [0.3, 3e-3])
def test_sliding_block_friction_does_not_depend_on_the_step(speed):
    """The same slide at a constant speed, cut into steps of 1e-3 … 1 s: the friction
    force is the rate law's μ N ṡ/√(ṡ² + v_ε²) for every step, to rounding; fast (0.3
    in/s, saturated) and slow (3e-3 in/s, against v_ε = 1e-2 in/s: 0.287 μ N) alike.
    A regularisation on the step's slip with a fixed ε = 1e-3 in gives 0.003 … 1.0 μ N here."""
    block = _block(n=2)
    k, pen, mu, v_eps = 1e3, 1e-3, 0.3, 1e-2
    contact = PenaltyContact(
        block, [Plane((0, 0, 0))], k, friction=mu, slip_rate_regularisation=v_eps
    )
    u0 = np.zeros(3 * len(block.X))
    u0[2::3] = -pen
    normal = k * block.area.sum() * pen
    expected = mu * normal * speed / np.hypot(speed, v_eps)
    for dt in (1e-3, 1e-2, 0.1, 1.0):
        contact.start_step(u0, dt)
        u = u0.copy()
        u[0::3] += speed * dt
        f, _K = contact.forces(u, 0.0)
        assert f[:, 0].sum() == pytest.approx(expected, rel=1e-12)


def test_friction_step_time_must_be_positive():
    contact = PenaltyContact(_block(n=1), [Plane((0, 0, 0))], 1e3, friction=0.3)
    with pytest.raises(ValueError, match=r"dt = 0\.0: a step's time must be > 0 s"):
        contact.start_step(np.zeros(3), 0.0)


def test_friction_tangent_matches_finite_differences():
    block = _block()
    contact = PenaltyContact(block, [Sphere(1.0, (0.1, 0.1, -1.0))], 1e3, friction=0.4)
    rng = np.random.default_rng(5)
    u0 = rng.uniform(-1e-3, 1e-3, 3 * len(block.X))
    u0[2::3] = -2e-3
    contact.start_step(u0, 1.0)  # ε = v_ε Δt = 1e-3 in: the slips below straddle it
    u = u0 + rng.uniform(-2e-4, 2e-4, u0.size)
    _f, K = contact.forces(u, 0.0)
    h = 1e-8
    for i in range(len(block.X)):
        for c in range(3):
            up, um = u.copy(), u.copy()
            up[3 * i + c] += h
            um[3 * i + c] -= h
            fp, _ = contact.forces(up, 0.0)
            fm, _ = contact.forces(um, 0.0)
            assert np.allclose((fp[i] - fm[i]) / (2 * h), K[i][:, c], rtol=1e-5, atol=1e-6)


def test_backward_euler_energy_identity():
    """One free mass under a constant force: W = ΔT + ½ m Δv² (the step's dissipation)."""
    block = _block(n=1)
    inertia = BackwardEulerInertia(block, np.array([2.0, 2.0, 2.0]))
    dt, force = 0.1, np.array([1.0, 0.0, 0.0])
    work = 0.0
    for _ in range(5):
        inertia.start_step(dt)
        # solve m (u − u_n − dt v_n)/dt² = f for u
        u = inertia.u_n + dt * inertia.v_n + dt**2 * force / inertia.m
        work += float(force @ (u - inertia.u_n)[0])
        _ke, diss = inertia.finish_step(u.ravel())
        work -= diss
    assert inertia.kinetic_energy() == pytest.approx(work, rel=1e-12)
