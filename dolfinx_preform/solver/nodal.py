"""Nodal terms of the coupled system: penalty contact with rigid tools, lumped inertia,
point springs.

All of them live on the membrane's P1 nodes (nodal quadrature), so residual and
tangent are per-node 3-vectors and 3 × 3 blocks, computed with numpy on the owned nodes
and added to the assembled F and J (:class:`..system.CoupledSystem` calls
``add_residual(u, F)`` and ``add_jacobian(u, J)`` on each term).

**Contact** (:class:`PenaltyContact`). Node i with tributary reference area a_i at current
position x_i = X_i + u_i and tool gap g(x_i) stores

    Π_i = ½ k a_i ⟨−g⟩²,   f_i = ∂Π_i/∂u_i = −k a_i ⟨−g⟩ n,
    K_i = k a_i (H(−g) n nᵀ − ⟨−g⟩ ∇²g),

with n = ∇g the tool's outward normal and k the penalty (psi/in: pressure per unit
penetration), so the contact pressure is p = k ⟨−g⟩. Frictionless by default; with a
Coulomb coefficient μ (:class:`PenaltyContact`, ``friction``) the tangential force is
regularised in one of two ways (``friction_law``):

* ``"stick_slip"`` (the default): a return mapping. Each node in contact carries an
  elastic slip e, |e| ≤ s_e (``stick_length``, in); it sticks with force μ p a_i e/s_e
  and slides at μ p a_i beyond s_e, so steady sliding feels the full Coulomb force
  whatever the load step, and a node held below it does not creep. The history e is
  committed after each converged step (:meth:`PenaltyContact.commit`).
* ``"slip_rate"``: on the slip *rate*, no history: a node sliding faster than v_ε
  feels μ p a_i, a slower one a share of it (viscous), whatever the load step.

(A regularisation on the step's slip, w/√(|w|² + ε²) with a fixed length ε and no
history, makes the friction vanish as the steps shrink: measured on the clamped drape at
cell 1/2 in, the punch force at 1.0 in fell from 0.145 to 0.071 lbf as loading.max_step
went from 0.1 to 0.0025 in.) Units: in, lbf, psi, s.

**Inertia** (:class:`BackwardEulerInertia`): lumped mass m_i, backward Euler,
f_i = m_i (u_i − u_i,n − Δt v_i,n) / Δt², K_i = m_i / Δt² I.

**Springs** (:class:`PointSpring`): ½ k (c · u_i − c · u_i,0)² on chosen nodes: used to
hold exact symmetry constraints that a Dirichlet condition on one component cannot
express (e.g. u_x = u_y on a diagonal node).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from petsc4py import PETSc  # isort: skip
import dolfinx.fem as fem  # isort: skip
import ufl  # isort: skip

__all__ = [
    "FRICTION_LAWS",
    "BackwardEulerInertia",
    "NodalSpace",
    "PairPenalty",
    "PenaltyContact",
    "PointSpring",
    "add_blocks",
]


#: Regularisations of the tools' Coulomb friction (:class:`PenaltyContact`).
FRICTION_LAWS = ("stick_slip", "slip_rate")

#: Margin (in) on :meth:`Tool.distance` within which :class:`PenaltyContact` evaluates a
#: tool's full :meth:`Tool.gap` (normal, curvature): ``distance`` and ``gap`` compute the
#: same g, so any margin above their round-off selects the same active nodes.
_NEAR = 1e-9


class NodalSpace:
    """Owned P1 nodes of the membrane space: reference positions and tributary areas."""

    def __init__(self, V):
        self.V = V
        imap = V.dofmap.index_map
        self.n_owned = imap.size_local
        self.X = V.tabulate_dof_coordinates()[: self.n_owned].copy()
        mesh = V.mesh
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 2})
        v = ufl.TestFunction(V)
        one = ufl.as_vector((1.0, 1.0, 1.0))
        b = fem.assemble_vector(fem.form(ufl.dot(one, v) * dx))
        b.scatter_reverse(_la_add())
        self.area = b.array.reshape(-1, 3)[: self.n_owned, 0].copy()  # in²
        r0 = imap.local_range[0]
        self.global_nodes = np.arange(r0, r0 + self.n_owned, dtype=PETSc.IntType)

    def positions(self, u: np.ndarray) -> np.ndarray:
        """Current positions X + u of the owned nodes (u: the local dof array)."""
        return self.X + u[: 3 * self.n_owned].reshape(-1, 3)


def _la_add():
    import dolfinx.la as la

    return la.InsertMode.add


def add_blocks(J: PETSc.Mat, nodes: np.ndarray, blocks: np.ndarray):
    """Add 3 × 3 diagonal blocks at global block rows ``nodes`` (owned) to J."""
    if len(nodes) == 0:
        return
    idx = np.ascontiguousarray(nodes, dtype=PETSc.IntType).reshape(-1, 1)
    J.setValuesBlockedRCV(
        idx, idx, np.ascontiguousarray(blocks, dtype=float), addv=PETSc.InsertMode.ADD_VALUES
    )


class _Term:
    """Something that adds nodal forces and 3 × 3 stiffness blocks."""

    def __init__(self, nodes: NodalSpace):
        self.nodes = nodes

    def forces(self, u: np.ndarray, load: float) -> tuple[np.ndarray, np.ndarray]:
        """(f, K): per owned node, (n, 3) and (n, 3, 3)."""
        raise NotImplementedError  # pragma: no cover

    def forces_at(self, u: np.ndarray, load: float, nodes: np.ndarray):
        """(f, K) at the owned nodes ``nodes`` (local indices) only."""
        f, K = self.forces(u, load)
        return f[nodes], K[nodes]

    def add_residual(self, u: np.ndarray, F: np.ndarray, load: float, weights=None):
        """Add f to F. ``weights`` = (nodes, w): only at those owned nodes, times w (one
        node of each orbit of a symmetry, times its size; see
        :class:`~.fundamental.FundamentalDomain`: the reduced Sᵀ F is the same)."""
        n = self.nodes.n_owned
        if weights is None:
            f, _ = self.forces(u, load)
            F[: 3 * n] += f.ravel()
            return
        nodes, w = weights
        f, _ = self.forces_at(u, load, nodes)
        F[: 3 * n].reshape(-1, 3)[nodes] += w[:, None] * f

    def add_jacobian(self, u: np.ndarray, J: PETSc.Mat, load: float, weights=None):
        """Add the blocks K to J (``weights`` as for :meth:`add_residual`)."""
        if weights is None:
            _, K = self.forces(u, load)
            glob = self.nodes.global_nodes
        else:
            nodes, w = weights
            _, K = self.forces_at(u, load, nodes)
            K = w[:, None, None] * K
            glob = self.nodes.global_nodes[nodes]
        sel = np.abs(K).reshape(len(K), 9).max(axis=1, initial=0.0) > 0.0
        add_blocks(J, glob[sel], K[sel])


class PenaltyContact(_Term):
    """Penalty obstacle contact of the membrane nodes with rigid ``tools``.

    Args:
        nodes: :class:`NodalSpace`.
        tools: :class:`~..tools.Tool` objects.
        penalty: k (psi/in), one for all tools.
        friction: Coulomb coefficient μ ≥ 0 (0: frictionless).
        friction_law: how the Coulomb law is regularised (:data:`FRICTION_LAWS`):

            * ``"stick_slip"``: elastic stick, then Coulomb sliding, by a return mapping
              with history. Each node in contact with a tool carries an elastic slip e
              (in, tangent to the tool), |e| ≤ s_e = ``stick_length``; the tangential
              force is μ N e / s_e. A step's trial e_tr = P(e_n + Δx) (P the tangent
              projector at the current position, Δx the step's motion): sticking while
              |e_tr| ≤ s_e, sliding at μ N e_tr / |e_tr| beyond. :meth:`commit` stores
              e_{n+1} = e_tr min(1, s_e / |e_tr|) after a converged step. Steady sliding
              feels the full μ N whatever the load step, and a node held below μ N does
              not creep.
            * ``"slip_rate"``: μ N ṡ/√(|ṡ|² + v_ε²), ṡ = w/Δt the slip rate over the step
              (w the step's slip, Δt its time, :meth:`start_step`), v_ε =
              ``slip_rate_regularisation`` (in/s); no history, but sliding slower than v_ε
              is viscous (it creeps under any force) and the stick stiffness μ N / (v_ε Δt)
              grows as the steps shrink.
        stick_length: s_e (in), the elastic slip of ``"stick_slip"`` before sliding.
        slip_rate_regularisation: v_ε (in/s) of ``"slip_rate"``.
        smoothing: δ (in) of :meth:`pressure_gap`, the penalty's C¹ rounding at first
            touch (0: the kinked ⟨p⟩). The kink makes Newton cycle: on the thesis drape,
            4–8 nodes at the holder's rounded rim went in and out of contact from one
            iteration to the next in the stalled attempts; with δ = 9e-5 in the thesis
            command took 5516 instead of 8045 iterations (docs/drape.md, "The Jacobian through
            DOLFINx's CSR, and a rounded penalty").
    """

    def __init__(
        self,
        nodes,
        tools,
        penalty: float,
        friction=0.0,
        slip_rate_regularisation=0.02,
        *,
        friction_law: str = "stick_slip",
        stick_length: float = 1e-3,
        smoothing: float = 0.0,
    ):
        super().__init__(nodes)
        if not smoothing >= 0.0:
            raise ValueError(f"smoothing = {smoothing!r}: must be >= 0 in")
        self.smoothing = float(smoothing)
        if friction_law not in FRICTION_LAWS:
            raise ValueError(f"friction_law = {friction_law!r}: must be one of {FRICTION_LAWS}")
        if not stick_length > 0.0:
            raise ValueError(f"stick_length = {stick_length!r}: must be > 0 in")
        self.tools = list(tools)
        self.k = float(penalty)
        self.mu = float(friction)
        self.law = friction_law
        self.s_e = float(stick_length)
        self.v_eps = float(slip_rate_regularisation)
        self.eps = self.v_eps  # slip (in) over which the step's friction saturates: v_ε Δt
        self.x_n = nodes.X.copy()  # positions at the start of the step (friction)
        # committed elastic slip per tool and owned node (in; "stick_slip")
        self.e_n = np.zeros((len(self.tools), nodes.n_owned, 3))
        self._cache = None

    @property
    def has_history(self) -> bool:
        """Whether the friction carries a state from step to step (:attr:`e_n`)."""
        return self.mu > 0.0 and self.law == "stick_slip"

    def start_step(self, u: np.ndarray, dt: float):
        """Begin a step of time ``dt`` (s) from the state u (the slip is measured from it)."""
        if not dt > 0.0:
            raise ValueError(f"dt = {dt!r}: a step's time must be > 0 s")
        self.x_n = self.nodes.positions(u).copy()
        self.eps = self.v_eps * float(dt)
        self._cache = None

    def commit(self, u: np.ndarray, load: float):
        """Store the elastic slips of the converged state u ("stick_slip"; call once per
        accepted step, after :meth:`start_step` of that step)."""
        if not self.has_history:
            return
        x = self.nodes.positions(u)
        e_new = np.zeros_like(self.e_n)
        for ti, (_tool, g, n, _H) in enumerate(self._tool_terms(x, load)):
            act = self._active(g)
            if act.any():
                e_tr = self._trial(ti, act, x, n[act])[0]
                r = np.linalg.norm(e_tr, axis=1)
                scale = np.minimum(1.0, self.s_e / np.maximum(r, 1e-300))
                e_new[ti, act] = e_tr * scale[:, None]
        self.e_n = e_new
        self._cache = None

    def _trial(self, ti, act, x, n):
        """(e_tr, v): the trial elastic slip P(e_n + Δx) and v = e_n + Δx."""
        v = x[act] - self.x_n[act]
        if self.law == "stick_slip":
            v = v + self.e_n[ti, act]
        e_tr = v - np.einsum("ni,ni->n", n, v)[:, None] * n
        return e_tr, v

    def _tool_terms(self, x, load):
        for tool in self.tools:
            g, n, H = tool.gap(x, load)
            yield tool, g, n, H

    def pressure_gap(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(φ, φ'): the normal force per unit penalty and area (in) as a function of the
        penetration p = −g, and its derivative. δ = ``smoothing`` 0: φ = ⟨p⟩. δ > 0:
        φ = (p + δ/2)² / (2δ) for |p| < δ/2, p beyond (C¹; the same force wherever a node
        is at least δ/2 in, e.g. the clamp's p/k)."""
        p = -g
        d = self.smoothing
        if d == 0.0:
            return np.maximum(p, 0.0), (p > 0.0).astype(float)
        q = np.clip(p + 0.5 * d, 0.0, d)
        return np.where(p >= 0.5 * d, p, q * q / (2 * d)), q / d

    @staticmethod
    def penetration_for(phi: float, smoothing: float) -> float:
        """The penetration p (in) at which :meth:`pressure_gap`'s φ equals ``phi`` > 0 (in)
        with rounding δ = ``smoothing``: φ itself where φ ≥ δ/2, √(2δφ) − δ/2 below."""
        d = float(smoothing)
        if phi >= 0.5 * d:
            return float(phi)
        return math.sqrt(2.0 * d * phi) - 0.5 * d

    def _active(self, g: np.ndarray) -> np.ndarray:
        return g < 0.5 * self.smoothing

    def forces(self, u, load):
        return self._forces(u, load, None)

    def forces_at(self, u, load, nodes):
        return self._forces(u, load, nodes)

    def _forces(self, u, load, nodes):
        """(f, K) at the owned nodes ``nodes`` (local indices; None: all of them)."""
        key = (load, nodes is None, u[: 3 * self.nodes.n_owned].tobytes())
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        x_all = self.nodes.positions(u)
        idx = np.arange(len(x_all)) if nodes is None else np.asarray(nodes)
        x = x_all[idx]
        a = self.nodes.area[idx]
        f = np.zeros_like(x)
        K = np.zeros((len(x), 3, 3))
        reach = 0.5 * self.smoothing + _NEAR
        for ti, tool in enumerate(self.tools):
            # the normal and curvature only where the cheap gap says a node may touch
            # (a few per cent of the nodes on the drape); elementwise, so the same values
            near = np.flatnonzero(tool.distance(x, load) < reach)
            if not len(near):
                continue
            g, n, H = tool.gap(x[near], load)
            keep = self._active(g)
            if not keep.any():
                continue
            act = near[keep]
            phi, dphi = self.pressure_gap(g[keep])
            ka = self.k * a[act]
            na, Ha = n[keep], H[keep]
            f[act] -= (ka * phi)[:, None] * na
            K[act] += ka[:, None, None] * (
                dphi[:, None, None] * na[:, :, None] * na[:, None, :] - phi[:, None, None] * Ha
            )
            if self.mu > 0.0:
                ft, Kt = self._friction(ti, idx[act], x_all, na, Ha, ka, phi, dphi)
                f[act] += ft
                K[act] += Kt
        self._cache = (key, (f, K))
        return f, K

    def _friction(self, ti, act, x, n, H, ka, phi, dphi):
        """The tool drags the node with −μ N t, N = k a ⟨−g⟩; its residual share is +μ N t.

        "slip_rate": t = w / √(|w|² + ε²), w = P Δx the step's slip and ε = v_ε Δt (so
        t = ṡ/√(|ṡ|² + v_ε²) with ṡ = w/Δt). "stick_slip": t = e_tr / max(|e_tr|, s_e),
        e_tr = P (e_n + Δx).

        The tangent is exact: with n = ∇g(x) rotating as the node moves (dn = ∇²g dx),
        d(P v)/du = P − (n · v) ∇²g − n (∇²g v)ᵀ for v = Δx (+ e_n).
        """
        eye = np.eye(3)[None]
        Pn = eye - n[:, :, None] * n[:, None, :]
        w, v = self._trial(ti, act, x, n)
        ww = np.einsum("ni,ni->n", w, w)
        if self.law == "stick_slip":
            r = np.sqrt(ww)
            slide = r > self.s_e
            rr = np.where(slide, r, self.s_e)
            t = w / rr[:, None]
            # d t / d w: (I − t tᵀ) / |w| sliding, I / s_e sticking
            tt = np.where(slide[:, None, None], t[:, :, None] * t[:, None, :], 0.0)
            dt_dw = (eye - tt) / rr[:, None, None]
        else:
            r = np.sqrt(ww + self.eps**2)
            t = w / r[:, None]
            dt_dw = (eye - t[:, :, None] * t[:, None, :]) / r[:, None, None]
        normal_force = ka * phi  # lbf
        f = self.mu * normal_force[:, None] * t
        nv = np.einsum("ni,ni->n", n, v)
        Hv = np.einsum("nij,nj->ni", H, v)
        dw = Pn - nv[:, None, None] * H - n[:, :, None] * Hv[:, None, :]
        K = self.mu * normal_force[:, None, None] * np.einsum("nij,njk->nik", dt_dw, dw)
        # dN/du = −k a n (the pressure grows as the gap closes)
        K -= self.mu * (ka * dphi)[:, None, None] * (t[:, :, None] * n[:, None, :])
        return f, K

    def step_scale(
        self, u: np.ndarray, du: np.ndarray, load: float, limit: float, nodes=None
    ) -> float:
        """The largest α ≤ 1 for which the update u + α du takes no owned node deeper
        than ``limit`` (in) into a tool it does not touch now (g > δ/2: no contact force
        and no contact tangent from that tool), the gap interpolated linearly between u
        and u + du; 1 when the whole update keeps every such node within ``limit``.
        Local to the rank (the caller reduces over ranks). The interpolation is exact on
        a plane; on a convex curved face (the sphere, the holder's rounded rim of radius
        ρ) a node moving a tangential t along it may end deeper by about t²/2ρ (5e-3 in
        on the 0.1 in rim: 1.2e-4 in), so the limit holds to first order there. A gap
        that is not finite at u (a diverging iterate) limits nothing.

        Why: Newton's tangent knows nothing of a tool that a node does not touch yet, so
        an update can plunge the node deep into it (measured on the thesis drape: 8e-3 in
        at the holder's rim in one iteration), and the next one pulls it back out again;
        the attempt then cycles and is cut back.

        ``nodes``: only these owned nodes (local indices), e.g. one of each orbit of a
        symmetry that u and du keep."""
        if not limit > 0.0:
            raise ValueError(f"limit = {limit!r}: must be > 0 in")
        x0 = self.nodes.positions(u)
        x1 = x0 + du[: 3 * self.nodes.n_owned].reshape(-1, 3)
        if nodes is not None:
            x0, x1 = x0[nodes], x1[nodes]
        alpha = 1.0
        for tool in self.tools:
            g0, g1 = tool.distance(x0, load), tool.distance(x1, load)
            sel = (g0 > 0.5 * self.smoothing) & np.isfinite(g0) & (g1 < -limit)
            if sel.any():  # g0 > −limit > g1: the crossing of −limit lies inside (0, 1)
                alpha = min(alpha, float(np.min((g0[sel] + limit) / (g0[sel] - g1[sel]))))
        return alpha

    def tool_force(self, u, load, tool) -> np.ndarray:
        """Total force (lbf, 3-vector summed over ranks) the membrane puts on ``tool``."""
        x = self.nodes.positions(u)
        g, n, _H = tool.gap(x, load)
        phi, _ = self.pressure_gap(g)
        local = ((self.k * self.nodes.area * phi)[:, None] * n).sum(axis=0)
        return -self.nodes.V.mesh.comm.allreduce(local)

    def max_penetration(self, u, load) -> float:
        x = self.nodes.positions(u)
        worst = 0.0
        for _tool, g, _n, _H in self._tool_terms(x, load):
            if len(g):
                worst = max(worst, float(np.max(-g, initial=0.0)))
        return self.nodes.V.mesh.comm.allreduce(worst, op=_max())

    def in_contact(self, u, load, tool) -> np.ndarray:
        """Boolean per owned node: touching ``tool`` (g ≤ 0)."""
        g, _n, _H = tool.gap(self.nodes.positions(u), load)
        return g <= 0.0


def _max():
    from mpi4py import MPI

    return MPI.MAX


@dataclass
class _State:
    u: np.ndarray
    v: np.ndarray


class BackwardEulerInertia(_Term):
    """Lumped-mass inertia of backward Euler with step Δt (s); mass in lbf·s²/in.

    ``start_step(u_n, v_n, dt)`` before a step; ``finish_step(u)`` returns the new
    velocity and the dissipated energy ½ Δvᵀ M Δv of the step (the backward-Euler energy
    identity: W_ext = ΔU + ΔT + ½ Δvᵀ M Δv).
    """

    def __init__(self, nodes, mass: np.ndarray):
        super().__init__(nodes)
        self.m = np.asarray(mass, float)[: 3 * nodes.n_owned].reshape(-1, 3)
        self.u_n = np.zeros_like(self.m)
        self.v_n = np.zeros_like(self.m)
        self.dt = 1.0

    def start_step(self, dt: float):
        self.dt = float(dt)

    def forces(self, u, load):
        return self.forces_at(u, load, slice(None))

    def forces_at(self, u, load, nodes):
        uu = u[: 3 * self.nodes.n_owned].reshape(-1, 3)[nodes]
        c = self.m[nodes] / self.dt**2
        f = c * (uu - self.u_n[nodes] - self.dt * self.v_n[nodes])
        K = np.zeros((len(uu), 3, 3))
        K[:, [0, 1, 2], [0, 1, 2]] = c
        return f, K

    def finish_step(self, u) -> tuple[float, float]:
        """Commit u: (kinetic energy, dissipated energy of the step), summed over ranks."""
        uu = u[: 3 * self.nodes.n_owned].reshape(-1, 3)
        v = (uu - self.u_n) / self.dt
        dv = v - self.v_n
        diss = 0.5 * float((self.m * dv * dv).sum())
        self.u_n = uu.copy()
        self.v_n = v
        kin = 0.5 * float((self.m * v * v).sum())
        comm = self.nodes.V.mesh.comm
        return comm.allreduce(kin), comm.allreduce(diss)

    def kinetic_energy(self) -> float:
        return self.nodes.V.mesh.comm.allreduce(0.5 * float((self.m * self.v_n**2).sum()))

    def snapshot(self) -> _State:
        return _State(self.u_n.copy(), self.v_n.copy())

    def restore(self, s: _State):
        self.u_n, self.v_n = s.u.copy(), s.v.copy()


class PointSpring(_Term):
    """½ k (c · u_i)² at the owned nodes ``local_nodes`` with direction c (unit 3-vector)."""

    def __init__(self, nodes, local_nodes: np.ndarray, direction, stiffness: float):
        super().__init__(nodes)
        self.sel = np.asarray(local_nodes, np.int64)
        c = np.asarray(direction, float)
        self.c = c / np.linalg.norm(c)
        self.k = float(stiffness)

    def forces(self, u, load):
        n = self.nodes.n_owned
        uu = u[: 3 * n].reshape(-1, 3)
        f = np.zeros((n, 3))
        K = np.zeros((n, 3, 3))
        if len(self.sel):
            f[self.sel] = self.k * (uu[self.sel] @ self.c)[:, None] * self.c
            K[self.sel] = self.k * np.outer(self.c, self.c)
        return f, K


class PairPenalty(_Term):
    """Ties node pairs: ½ k |u_a − M u_b|² for each pair (a, b, M), M a 3 × 3 orthogonal
    map (a mirror: the constraint u(g X) = g u(X) of a symmetry g). a = b is allowed
    (a node on the mirror: (I − M) u_a = 0).

    Args:
        nodes: :class:`NodalSpace`.
        pairs: (m, 2) global node indices (a, b), the same on every rank.
        maps: (m, 3, 3) the M of each pair.
        stiffness: k (lbf/in).

    The partners of a rank's nodes may be owned anywhere: the nodal displacements are
    gathered on every rank at each evaluation (3 doubles a node), and the off-diagonal
    blocks are added by global index (the Jacobian's pattern grows once, at the first
    assembly). Collective.
    """

    def __init__(self, nodes, pairs: np.ndarray, maps: np.ndarray, stiffness: float):
        super().__init__(nodes)
        comm = nodes.V.mesh.comm
        self.comm = comm
        self.k = float(stiffness)
        pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
        self.maps = np.asarray(maps, float).reshape(-1, 3, 3)
        self._counts = comm.allgather(nodes.n_owned)
        r0 = int(nodes.V.dofmap.index_map.local_range[0])  # ranks own consecutive nodes
        n = nodes.n_owned
        self.a, self.b = pairs[:, 0], pairs[:, 1]
        self._own_a = np.flatnonzero((self.a >= r0) & (self.a < r0 + n))
        self._own_b = np.flatnonzero((self.b >= r0) & (self.b < r0 + n))
        self.r0 = r0
        self._tangent()

    def _all_u(self, u: np.ndarray) -> np.ndarray:
        own = np.ascontiguousarray(u[: 3 * self.nodes.n_owned])
        out = np.empty(3 * int(np.sum(self._counts)))
        self.comm.Allgatherv(own, (out, [3 * c for c in self._counts]))
        return out.reshape(-1, 3)

    def violation(self, u: np.ndarray) -> np.ndarray:
        """u_a − M u_b per pair (m, 3), on every rank (in). Collective."""
        U = self._all_u(u)
        return U[self.a] - np.einsum("mij,mj->mi", self.maps, U[self.b])

    def add_residual(self, u, F, load, weights=None):
        if weights is not None:
            raise ValueError("PairPenalty: the ties are not assembled on a fundamental domain")
        r = self.k * self.violation(u)
        f = np.zeros((self.nodes.n_owned, 3))
        ia, ib = self._own_a, self._own_b
        np.add.at(f, self.a[ia] - self.r0, r[ia])
        np.add.at(f, self.b[ib] - self.r0, -np.einsum("mji,mj->mi", self.maps[ib], r[ib]))
        F[: 3 * self.nodes.n_owned] += f.ravel()

    def add_jacobian(self, u, J, load, weights=None):
        if weights is not None:
            raise ValueError("PairPenalty: the ties are not assembled on a fundamental domain")
        J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        if len(self._rows):
            J.setValuesBlockedRCV(
                self._rows, self._cols, self._blocks, addv=PETSc.InsertMode.ADD_VALUES
            )

    def _tangent(self):
        """The constant tangent's blocks by global node (row, column): k I and −k M on
        a's row, k MᵀM and −k Mᵀ on b's, for the pairs whose a or b this rank owns."""
        k, M = self.k, self.maps
        ia, ib = self._own_a, self._own_b
        rows = np.concatenate([self.a[ia], self.a[ia], self.b[ib], self.b[ib]])
        cols = np.concatenate([self.a[ia], self.b[ia], self.b[ib], self.a[ib]])
        blocks = np.concatenate(
            [
                np.broadcast_to(k * np.eye(3), (len(ia), 3, 3)),
                -k * M[ia],
                k * np.einsum("mji,mjk->mik", M[ib], M[ib]),
                -k * np.transpose(M[ib], (0, 2, 1)),
            ]
        )
        self._rows = np.ascontiguousarray(rows, dtype=PETSc.IntType).reshape(-1, 1)
        self._cols = np.ascontiguousarray(cols, dtype=PETSc.IntType).reshape(-1, 1)
        self._blocks = np.ascontiguousarray(blocks, dtype=float)
