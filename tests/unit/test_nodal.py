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
        block,
        [Plane((0, 0, 0))],
        k,
        friction=mu,
        slip_rate_regularisation=v_eps,
        friction_law="slip_rate",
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
        block,
        [Plane((0, 0, 0))],
        k,
        friction=mu,
        slip_rate_regularisation=v_eps,
        friction_law="slip_rate",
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


def _slide(contact, u0, steps, load=0.0):
    """Move every node of the block by the x offsets ``steps`` (in, after u0), one
    committed step of 0.01 s each; the friction force (residual share, lbf) per step."""
    u, out = u0.copy(), []
    for dx in steps:
        contact.start_step(u, 0.01)
        u = u.copy()
        u[0::3] += dx
        out.append(contact.forces(u, load)[0][:, 0].sum())
        contact.commit(u, load)
    return np.array(out)


def _pressed_block(mu=0.3, s_e=1e-3, n=2):
    block = _block(n=n)
    k, pen = 1e3, 1e-3
    contact = PenaltyContact(block, [Plane((0, 0, 0))], k, friction=mu, stick_length=s_e)
    u0 = np.zeros(3 * len(block.X))
    u0[2::3] = -pen
    return contact, u0, mu * k * block.area.sum() * pen  # lbf: μ N


@pytest.mark.parametrize("step", [2e-4, 1e-3, 5e-3, 0.05])
def test_stick_slip_friction_slides_at_mu_n_whatever_the_step(step):
    """``friction_law = "stick_slip"``: a block dragged 0.1 in along x in steps of 2e-4 …
    0.05 in feels the full Coulomb force μ N (to rounding) once it has slipped more than
    the stick length s_e = 1e-3 in, for every step size; before that, the elastic
    μ N · slip / s_e. (The slip-rate law gives μ N ṡ/√(ṡ² + v_ε²) instead, and the
    step-slip law before it 0.003 … 1.0 μ N.)"""
    contact, u0, mu_n = _pressed_block()
    n = round(0.1 / step)
    f = _slide(contact, u0, [step] * n)
    slip = step * np.arange(1, n + 1)
    np.testing.assert_allclose(f, mu_n * np.minimum(slip / 1e-3, 1.0), rtol=1e-12)


def test_stick_slip_friction_holds_without_creep_and_reverses():
    """Pushed 0.5 s_e and then held still, the block keeps ½ μ N (no creep: the slip-rate
    law falls to 0 at rest); dragged on it slides at μ N; moved back by s_e it unloads
    elastically to 0, and slides back at −μ N beyond that."""
    contact, u0, mu_n = _pressed_block()
    f = _slide(contact, u0, [5e-4, 0.0, 0.0, 0.01, -1e-3, -1e-3, -0.01])
    np.testing.assert_allclose(f, mu_n * np.array([0.5, 0.5, 0.5, 1, 0, -1, -1]), atol=1e-14)
    rate = PenaltyContact(
        contact.nodes, contact.tools, contact.k, friction=0.3, friction_law="slip_rate"
    )
    assert abs(_slide(rate, u0, [5e-4, 0.0])[1]) < 1e-14  # the rate law lets go at rest


def test_stick_slip_history_is_dropped_off_contact():
    """A node that leaves the tool forgets its elastic slip: back in contact it starts
    from stick again."""
    contact, u0, _mu_n = _pressed_block()
    _slide(contact, u0, [0.01])
    assert np.abs(contact.e_n).max() == pytest.approx(1e-3)
    lifted = u0.copy()
    lifted[2::3] = 1e-3
    contact.start_step(u0, 0.01)
    contact.commit(lifted, 0.0)
    assert np.abs(contact.e_n).max() == 0.0


def test_friction_bad_inputs():
    block = _block(n=1)
    with pytest.raises(ValueError, match=r"friction_law = 'dry': must be one of"):
        PenaltyContact(block, [Plane((0, 0, 0))], 1e3, friction=0.3, friction_law="dry")
    with pytest.raises(ValueError, match=r"stick_length = 0\.0: must be > 0 in"):
        PenaltyContact(block, [Plane((0, 0, 0))], 1e3, friction=0.3, stick_length=0.0)


def _assert_tangent_is_the_force_derivative(contact, block, u, K, h=1e-8):
    """Each node's 3 × 3 tangent block against central differences of its force."""
    for i in range(len(block.X)):
        for c in range(3):
            up, um = u.copy(), u.copy()
            up[3 * i + c] += h
            um[3 * i + c] -= h
            fp, _ = contact.forces(up, 0.0)
            fm, _ = contact.forces(um, 0.0)
            assert np.allclose((fp[i] - fm[i]) / (2 * h), K[i][:, c], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("law", ["slip_rate", "stick_slip"])
def test_friction_tangent_matches_finite_differences(law):
    """On a sphere (the normal turns with the node), the friction tangent is the
    derivative of its force: with the slip-rate law, ε = v_ε Δt = 1e-3 in and slips that
    straddle it; with the stick-slip law, a committed elastic slip e_n and a stick length
    (2e-4 in) that some nodes' trial slips pass (sliding) and some do not (sticking)."""
    block = _block()
    sphere = Sphere(10.0, (0.1, 0.1, -10.0))  # every node of the block touches it
    contact = PenaltyContact(
        block, [sphere], 1e3, friction=0.4, friction_law=law, stick_length=2e-4
    )
    rng = np.random.default_rng(5)
    u0 = rng.uniform(-1e-3, 1e-3, 3 * len(block.X))
    u0[2::3] = -2e-3
    if law == "stick_slip":
        contact.start_step(u0 - rng.uniform(-2e-4, 2e-4, u0.size), 1.0)
        contact.commit(u0, 0.0)
        assert np.abs(contact.e_n).max() > 0
    contact.start_step(u0, 1.0)
    u = u0 + rng.uniform(-2e-4, 2e-4, u0.size)
    _f, K = contact.forces(u, 0.0)
    if law == "stick_slip":  # both regimes are checked, on nodes in contact
        x = block.positions(u)
        g, n, _H = sphere.gap(x, 0.0)
        act = g < 0.0
        r = np.linalg.norm(contact._trial(0, act, x, n[act])[0], axis=1)
        assert (r > 2e-4).any() and (r < 2e-4).any()
    _assert_tangent_is_the_force_derivative(contact, block, u, K)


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


def test_contact_smoothing_is_c1_and_keeps_the_force_beyond_half_its_width():
    """φ(p) of ``smoothing`` δ: 0 below −δ/2, (p + δ/2)² / 2δ within ±δ/2, p beyond; φ
    and φ' continuous at ±δ/2; ``penetration_for`` inverts φ (the clamp's offset)."""
    d = 1e-4
    contact = PenaltyContact(_block(n=1), [Plane((0, 0, 0))], 1e3, smoothing=d)
    p = np.array([-1e-3, -0.5 * d, -0.25 * d, 0.0, 0.25 * d, 0.5 * d, 2e-3])
    phi, dphi = contact.pressure_gap(-p)
    q = p + 0.5 * d
    expect = np.where(p >= 0.5 * d, p, np.where(p > -0.5 * d, q * q / (2 * d), 0.0))
    assert np.allclose(phi, expect, rtol=0, atol=1e-18)
    assert np.allclose(dphi, np.clip(q / d, 0.0, 1.0), rtol=0, atol=1e-15)
    e = 1e-12  # continuity of φ and φ' across ±δ/2
    for p0 in (-0.5 * d, 0.5 * d):
        f2, df2 = contact.pressure_gap(-np.array([p0 - e, p0 + e]))
        assert abs(f2[1] - f2[0]) < 10 * e and abs(df2[1] - df2[0]) < 1e-7
    for target in (1e-6, 4.57e-5, 3e-4):  # below and above δ/2
        pen = PenaltyContact.penetration_for(target, d)
        assert contact.pressure_gap(np.array([-pen]))[0][0] == pytest.approx(target, rel=1e-12)
    unsmoothed = PenaltyContact(_block(n=1), [Plane((0, 0, 0))], 1e3)
    phi0, dphi0 = unsmoothed.pressure_gap(-p)
    assert np.array_equal(phi0, np.maximum(p, 0.0)) and np.array_equal(dphi0, p > 0)
    with pytest.raises(ValueError, match=r"smoothing = -1e-05: must be >= 0 in"):
        PenaltyContact(_block(n=1), [Plane((0, 0, 0))], 1e3, smoothing=-1e-5)


@pytest.mark.parametrize("law", ["slip_rate", "stick_slip"])
def test_smoothed_contact_tangent_matches_finite_differences(law):
    """With the rounding (δ = 2e-3 in) and friction on a sphere: nodes on both sides of
    −δ/2 < p < δ/2 and beyond it, the tangent the derivative of the force."""
    block = _block()
    sphere = Sphere(10.0, (0.1, 0.1, -10.0))
    d = 2e-3
    contact = PenaltyContact(
        block, [sphere], 1e3, friction=0.4, friction_law=law, stick_length=2e-4, smoothing=d
    )
    rng = np.random.default_rng(7)
    u0 = rng.uniform(-1e-3, 1e-3, 3 * len(block.X))
    u0[2::3] = rng.uniform(-3e-3, 1e-3, len(block.X))
    contact.start_step(u0, 1.0)
    u = u0 + rng.uniform(-2e-4, 2e-4, u0.size)
    g = sphere.gap(block.positions(u), 0.0)[0]
    assert (np.abs(g) < 0.5 * d).any() and (g < -0.5 * d).any()
    _f, K = contact.forces(u, 0.0)
    _assert_tangent_is_the_force_derivative(contact, block, u, K)


def test_step_scale_stops_a_free_node_at_the_limit_and_leaves_touching_ones():
    """``PenaltyContact.step_scale``: on a plane (gap linear along the update) α takes a
    free node exactly to ``limit`` inside; a node within the rounding already (g < δ/2)
    and a free node that stays within the limit do not cut the update; the deepest
    plunge wins; a bad limit is refused."""
    d, limit = 1e-4, 1e-3
    block = _block(n=2)  # 4 nodes at z = 0
    contact = PenaltyContact(block, [Plane((0, 0, -0.01))], 1e3, smoothing=d)
    u = np.zeros(12)
    u[2::3] = [0.0, 0.0, -0.01 + 0.4 * d, 0.0]  # node 2 touches (g = 0.4 δ < δ/2)
    du = np.zeros(12)
    du[2::3] = [-0.03, -0.0105, -0.05, 0.0]  # node 0 plunges 0.02 in, node 1 0.0005 in
    alpha = contact.step_scale(u, du, 0.0, limit)
    assert alpha == pytest.approx((0.01 + limit) / 0.03, rel=1e-12)  # node 0 to −limit
    g_new = (block.positions(u + alpha * du)[:, 2] + 0.01)[0]
    assert g_new == pytest.approx(-limit, rel=1e-9)
    du[2] = 0.0  # without node 0: nothing plunges deeper than the limit
    assert contact.step_scale(u, du, 0.0, limit) == 1.0
    with pytest.raises(ValueError, match=r"limit = 0.0: must be > 0 in"):
        contact.step_scale(u, du, 0.0, 0.0)


def test_contact_evaluates_the_tools_near_the_nodes_only_and_gets_the_same_forces():
    """PenaltyContact takes a tool's normal and curvature only at the nodes its cheap
    distance puts within reach (δ/2 plus a round-off margin); the forces and tangents must
    be those of evaluating ``gap`` at every node (the reference here), to the bit: nodes
    round the holder's rounded rim and its opening's corner, on the flat between the plates,
    on the punch, in the smoothing band 0 ≤ g < δ/2 and out of reach, with stick-slip
    friction and a committed slip."""
    rng = np.random.default_rng(11)
    n = 400
    X = np.column_stack(
        [rng.uniform(-0.3, 3.3, n), rng.uniform(-0.3, 3.3, n), rng.uniform(-2e-3, 2e-3, n)]
    )
    # 40 nodes on the flat of the upper plate, just short of touching: 0 < g < δ/2
    X[:40] = np.column_stack(
        [rng.uniform(3.05, 3.3, 40), rng.uniform(0.0, 3.0, 40), 1e-3 - rng.uniform(0, 1.2e-5, 40)]
    )
    block = SimpleNamespace(
        X=X,
        area=rng.uniform(0.5, 1.5, n) * 1e-2,
        n_owned=n,
        global_nodes=np.arange(n),
        V=SimpleNamespace(mesh=SimpleNamespace(comm=MPI.COMM_SELF)),
        positions=lambda u: X + u[: 3 * n].reshape(-1, 3),
    )
    plates = [
        HolderPlate(1.5, 5.0, side=s, z0=s * 1e-3, center=(1.5, 1.5), edge_radius=0.1)
        for s in (1, -1)
    ]
    punch = Sphere(2.0, (1.5, 1.5, -1.95))  # up 0.05 in through the blank at the centre
    tools = [punch, *plates]
    delta = 2.5e-5
    contact = PenaltyContact(block, tools, 1e3, friction=0.3, smoothing=delta)

    def moved(scale):
        du = rng.uniform(-scale, scale, 3 * n)
        du[2 : 3 * 40 : 3] = 0.0  # the band's nodes move in plane only
        return du

    u0 = moved(2e-4)
    contact.start_step(u0, 1.0)
    contact.commit(u0 + moved(1e-4), 0.0)
    u = u0 + moved(1e-4)
    f, K = contact.forces(u, 0.0)

    x = block.positions(u)
    f_ref, K_ref = np.zeros_like(x), np.zeros((n, 3, 3))
    reached = 0
    for ti, tool in enumerate(tools):
        g, nrm, H = tool.gap(x, 0.0)
        act = g < 0.5 * delta
        assert act.any() and not act.all(), tool.name
        reached += int(((g >= 0.0) & act).sum())
        phi, dphi = contact.pressure_gap(g[act])
        ka = contact.k * block.area[act]
        na = nrm[act]
        f_ref[act] -= (ka * phi)[:, None] * na
        K_ref[act] += ka[:, None, None] * (
            dphi[:, None, None] * na[:, :, None] * na[:, None, :] - phi[:, None, None] * H[act]
        )
        ft, Kt = contact._friction(ti, np.flatnonzero(act), x, na, H[act], ka, phi, dphi)
        f_ref[act] += ft
        K_ref[act] += Kt
    assert reached > 0  # the band 0 ≤ g < δ/2 was exercised
    np.testing.assert_array_equal(f, f_ref)
    np.testing.assert_array_equal(K, K_ref)
    sub = np.sort(rng.choice(n, 100, replace=False))
    f_sub, K_sub = contact.forces_at(u, 0.0, sub)
    np.testing.assert_array_equal(f_sub, f_ref[sub])
    np.testing.assert_array_equal(K_sub, K_ref[sub])
