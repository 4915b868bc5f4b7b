"""Explicit central differences for the sliding-tow system (:class:`.sliding.SlidingSystem`).

The unknowns are those of the sliding system, [membrane dofs owned | tow dofs owned]: the
tows have their own displacement, tied to the membrane by a normal penalty k_n and a
sliding stiffness k_s per unit tow length (lbf/in²). The integrator is
:class:`.explicit.CentralDifference` (velocity Verlet, see :mod:`.explicit`) on that
layout (:class:`SlidingCentralDifference`), driven by the system's
``assemble_unconstrained_residual``.

**Mass** (:func:`sliding_lumped_mass`, row-sum lumping): the tows' line density ρ_f A on
the tow dofs (half a segment to each end), the transition medium's fictitious areal density
ρ_m t₀ (:data:`.explicit.MEDIUM_DENSITY`, 1 % of the fibre's) on the membrane dofs. In the
thesis formulation the membrane nodes carry the tows' mass; here they carry only their
own, about 1/35 of a tow node's at cell 2/3 in.

**Stable step** (:func:`sliding_stable_time_step`): the smallest of

* the tows' axial estimate (2 / ω_e of each segment, with its selective mass if any, as in
  :func:`.explicit.stable_time_step`);
* the membrane's own estimate (ℓ / c with c² = D_max t₀ / μ, μ the areal mass of the
  membrane nodes alone);
* the **tie**: a tow node i and the membrane node it is tied to form a two-mass spring of
  stiffness κ_i = ∫ k_n φ_i dL₀ = k_n · (tributary tow length), so
  ω_i² = κ_i (1 / m_s + 1 / m_t) (a fully prescribed side contributes no 1/m), plus the
  membrane's own ω² at that node, (D_max t₀ / μ_i) (2 / ℓ)² (μ_i the node's areal mass,
  ℓ of its quads). κ_i is the row sum of the tie's normal stiffness, an upper bound of
  its nodal eigenvalue. Checked against the largest eigenvalue of K φ = ω² M φ of the
  assembled system (tests): 0.99999 of 2 / ω_max with the scaled mass, where the tie
  controls; the tows' axial estimate 1.0000003 (k_s along the tow adds its bit).

With the physical mass the tows' axial step controls, the tie's is close: at cell 2/3 in
(k_n = 1440 lbf/in², tributary length 0.943 in, m_s = 1.6e-8, m_t = 5.7e-7 lbf·s²/in)
the tie's step is 6.8e-6 s. Even a rigid, infinitely heavy membrane leaves the tow node
on its tie spring with 2 √(m_t / κ) = 2 √(ρ_f A / k_n) = 4.1e-5 s, whatever the mesh: no
target step above that is reachable without adding mass
to the tows' translations (which slows the trellising: the same as a longer loading time).

**Mass scaling of the membrane nodes** (:func:`sliding_mass_scale`) to a target step
dt: with ω_t = 2 · safety / dt, each membrane node tied to a tow node gets
m_s ≥ κ / (ω_t² − κ / m_t), and every membrane node the areal mass its quads need for their
own step, D_max t₀ (dt / (safety ℓ))²; tow nodes whose tie alone is too fast
(κ / m_t > ω_t² / 2) get m_t ≥ 2κ / ω_t², and with ``scale_tows`` every tow segment whose
axial step is too short gets its density raised as in :func:`.explicit.mass_scale`. The
added mass is reported (``added_ratio``). The default target (:func:`sliding_auto_target`,
``SLIDING_AUTO`` = 0.7 of the tie's rigid-membrane limit times the safety factor) gives
the membrane nodes about the mass of the tow nodes they are tied to (m_s = 0.96 m_t) and
adds nothing to the tows: the membrane, fictitious, then weighs about what the tows weigh
(added mass 0.88 of the physical mass at cell 2/3 in: the clamped nodes get none) and the
tie controls at the target. Measured at cell 2/3 in: physical steps 4.5e-6 s (tows),
6.8e-6 s (tie), 7.0e-5 s (membrane); with the default target 2.59e-5 s the tows' axial
mass is raised 40-fold by the selective mass, the membrane's own step is 4.1e-4 s.

Which mass: the selective one. Conventional scaling of the tows to the same step raises
their translational mass (72-fold at cell 1/2 in), which slows the trellising as much as
a loading time 8.5 times longer would (on the thesis formulation it was far from
quasi-static at the same loading time); the physical lumped mass needs a 6.4 times
smaller step. ``benchmarks/explicit_sliding_convergence.py`` compares the selective with
the physical lumped mass.

**Selective mass** on the tow block (:class:`SlidingSelectiveMass`): the same mass on
each tow segment's axial stretching as :class:`.explicit.SelectiveMass`, assembled on the
tow space itself (no injection: the tows have their own unknowns), M_t = diag(m_t) + A; it
slows the tows' axial modes to the target step and leaves their translations and
rotations (the trellising, and the tie's transverse mode) with their lumped mass. Each
step solves the membrane block diagonally and the tow block by a sparse Cholesky
factorisation (MUMPS), refreshed with the tows' current direction as in
:class:`.explicit.CentralDifference`.

Units: inch, lbf, s, psi; mass lbf·s²/in; stiffness per unit length lbf/in².
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import ufl
from mpi4py import MPI

from ..checks import positive
from ..exceptions import InputError
from .explicit import (
    CentralDifference,
    Densities,
    ExplicitError,
    SelectiveMass,
    StableStep,
    _assemble_lumped,
    _ConstrainedCholesky,
    _DiagonalOperator,
    _membrane_cells,
    _membrane_steps,
    _sum_owned,
    _tow_cells,
    _tow_steps,
    _tributary_area,
    membrane_wave_modulus,
)

from petsc4py import PETSc  # isort: skip
import dolfinx.fem as fem  # isort: skip
import dolfinx.fem.petsc as fem_petsc  # isort: skip
import dolfinx.la as la  # isort: skip

__all__ = [
    "SLIDING_AUTO",
    "SlidingCentralDifference",
    "SlidingMass",
    "SlidingSelectiveMass",
    "SlidingStableStep",
    "sliding_auto_target",
    "sliding_lumped_mass",
    "sliding_mass_scale",
    "sliding_stable_time_step",
    "tie_limit",
]

#: Default target step: this fraction of the tie's rigid-membrane limit 2 √(m_t / κ)
#: (times the safety factor); the membrane nodes then get m_s = 0.96 m_t.
SLIDING_AUTO = 0.7


# --- layout ----------------------------------------------------------------------------


def _bc_rows(system) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Prescribed owned rows of the sliding system's unknowns (local: membrane rows
    [0, ns), tow rows ns + [0, nt)), their offsets and rates (from ``set_dirichlet``)."""
    return (
        np.asarray(system._bc_rows, dtype=np.int64),
        np.asarray(system._bc_offset, dtype=float),
        np.asarray(system._bc_rate, dtype=float),
    )


def _prescribed_blocks(system) -> tuple[np.ndarray, np.ndarray]:
    """Node blocks (local, ghosts included) of the membrane and of the tows whose three
    dofs are all prescribed."""
    rows, _, _ = _bc_rows(system)
    out = []
    for V, sel, shift in (
        (system.Vs, rows < system.ns, 0),
        (system.Vt, rows >= system.ns, system.ns),
    ):
        f = fem.Function(V)
        f.x.array[rows[sel] - shift] = 1.0
        f.x.scatter_forward()
        out.append(f.x.array.reshape(-1, 3).min(axis=1) > 0.5)
    return out[0], out[1]


def _tow_dx(system):
    return ufl.Measure("dx", domain=system.preform.tows, metadata={"quadrature_degree": 1})


def _tie_stiffness(system) -> np.ndarray:
    """κ_i = ∫ k_n φ_i dL₀ per tow node block (local, ghosts updated), lbf/in."""
    data = system.__dict__.setdefault("_explicit_tie", {})
    if "kappa" not in data:
        kappa = _assemble_lumped(system.Vt, system.k_normal, _tow_dx(system))
        data["kappa"] = kappa.x.array[0::3].copy()
    return data["kappa"]


def _at_tows(system, f_s: fem.Function) -> np.ndarray:
    """P f_s per tow node block (local, ghosts updated): a membrane nodal value at the tow
    nodes tied to it."""
    out = fem.Function(system.Vt)
    system.P.mult(f_s.x.petsc_vec, out.x.petsc_vec)
    out.x.scatter_forward()
    return out.x.array[0::3].copy()


# --- mass ------------------------------------------------------------------------------


@dataclass
class SlidingMass:
    """Lumped mass of the sliding system (lbf·s²/in, per direction).

    Attributes:
        function: the membrane dofs' mass (membrane P1 vector function, ghosts updated).
        tow_function: the tow dofs' mass (tow P1 vector function, ghosts updated).
        tow, medium: physical mass of the tows and of the transition medium.
        added: mass added by mass scaling (``added_membrane`` + ``added_tow``).
        tow_scale: density factor (≥ 1) of each owned tow cell.
    """

    function: fem.Function
    tow_function: fem.Function
    tow: float
    medium: float
    tow_scale: np.ndarray
    added_membrane: float = 0.0
    added_tow: float = 0.0
    mu = None  # no selective mass

    @property
    def added(self) -> float:
        return self.added_membrane + self.added_tow

    @property
    def physical(self) -> float:
        return self.tow + self.medium

    @property
    def total(self) -> float:
        return self.physical + self.added

    @property
    def added_ratio(self) -> float:
        """Added over physical mass."""
        return self.added / self.physical if self.physical > 0 else math.inf

    @property
    def owned(self) -> np.ndarray:
        """Mass of the owned unknowns, [membrane | tows] (a copy)."""
        ns = self.function.function_space.dofmap.index_map.size_local * 3
        nt = self.tow_function.function_space.dofmap.index_map.size_local * 3
        return np.concatenate([self.function.x.array[:ns], self.tow_function.x.array[:nt]])

    def operator(self, pdofs: np.ndarray, p_rate: np.ndarray):
        return _DiagonalOperator(self.owned, pdofs, p_rate)

    def destroy(self):
        pass


def sliding_lumped_mass(system, densities: Densities | None = None) -> SlidingMass:
    """The physical lumped mass: ρ_f A per unit tow length on the tow dofs, ρ_m t₀ per unit
    membrane area on the membrane dofs (collective)."""
    densities = densities or Densities()
    line = densities.fibre * system.tow.section.area  # lbf·s²/in²
    areal = densities.medium * system.medium.params.thickness  # lbf·s²/in³
    dx_s = ufl.Measure("dx", domain=system.preform.membrane, metadata={"quadrature_degree": 2})
    m_t = _assemble_lumped(system.Vt, line, _tow_dx(system))
    m_s = _assemble_lumped(system.Vs, areal, dx_s) if areal > 0 else fem.Function(system.Vs)
    n_cells = system.preform.tows.topology.index_map(1).size_local
    return SlidingMass(
        function=m_s,
        tow_function=m_t,
        tow=_sum_owned(m_t),
        medium=_sum_owned(m_s),
        tow_scale=np.ones(n_cells),
    )


# --- stable step -----------------------------------------------------------------------


@dataclass(frozen=True)
class SlidingStableStep(StableStep):
    """Critical steps (s) of the tows' axial modes, the membrane and the tie."""

    tie: float = math.inf  # s

    @property
    def critical(self) -> float:
        return min(self.tow, self.membrane, self.tie)

    @property
    def controlling(self) -> str:
        steps = {"tows": self.tow, "membrane": self.membrane, "tie": self.tie}
        return min(steps, key=steps.get)

    def as_dict(self) -> dict[str, float | str]:
        return {
            "tow_s": self.tow,
            "membrane_s": self.membrane,
            "tie_s": self.tie,
            "safety": self.safety,
            "dt_s": self.dt,
            "controlling": self.controlling,
        }


def _inverse(m: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """1 / m, 0 where the block is prescribed (it does not move), inf where m = 0."""
    with np.errstate(divide="ignore"):
        inv = np.where(m > 0, 1.0 / np.where(m > 0, m, 1.0), np.inf)
    return np.where(fixed, 0.0, inv)


def _membrane_w2_at_tows(system, mass, fixed_s: np.ndarray) -> np.ndarray:
    """The membrane's own frequency at each node, ω_m,i² = (D_max t₀ / μ_i) · max over the
    node's quads of (2 / ℓ)², μ_i the node's areal mass (its own, not the quad's lightest:
    the corner nodes on no tow are light), at the tow nodes tied to it (local tow blocks,
    ghosts updated; 0 for prescribed membrane nodes)."""
    _, ell, blocks = _membrane_cells(system)
    a = _tributary_area(system)
    m = mass.function.x.array[0::3]
    D = membrane_wave_modulus(system.medium.params) * system.medium.params.thickness
    w2_m = fem.Function(system.Vs)  # per membrane node (x component)
    k2 = np.zeros(len(a))
    for k in range(blocks.shape[1] if len(blocks) else 0):
        np.maximum.at(k2, blocks[:, k], (2.0 / ell) ** 2)
    w2_m.x.array[0::3] = k2
    vec = w2_m.x.petsc_vec
    vec.ghostUpdate(addv=PETSc.InsertMode.MAX_VALUES, mode=PETSc.ScatterMode.REVERSE)
    w2_m.x.scatter_forward()
    with np.errstate(divide="ignore", invalid="ignore"):
        w2 = np.where(m > 0, D * a * w2_m.x.array[0::3] / np.where(m > 0, m, 1.0), np.inf)
    w2_m.x.array[0::3] = np.where(fixed_s, 0.0, w2)
    return _at_tows(system, w2_m)


def _tie_steps(system, mass) -> np.ndarray:
    """Per owned tow node block: 2 / ω_i, ω_i² = κ_i (1 / m_s + 1 / m_t) + ω_m², ω_m² of
    the tied membrane node (:func:`_membrane_w2_at_tows`: the membrane's stiffness acts on
    the same node), in s."""
    fixed_s, fixed_t = _prescribed_blocks(system)
    kappa = _tie_stiffness(system)
    m_t = mass.tow_function.x.array[0::3]
    flag = fem.Function(system.Vs)
    flag.x.array[0::3] = fixed_s.astype(float)
    m_s = _at_tows(system, mass.function)
    fs_t = _at_tows(system, flag) > 0.5
    w2 = kappa * (_inverse(m_s, fs_t) + _inverse(m_t, fixed_t))
    w2 = w2 + _membrane_w2_at_tows(system, mass, fixed_s)
    n = system.Vt.dofmap.index_map.size_local
    w2 = w2[:n]
    with np.errstate(divide="ignore"):
        return np.where(w2 > 0, 2.0 / np.sqrt(w2), np.inf)


def sliding_stable_time_step(
    system,
    mass,
    densities: Densities | None = None,
    safety: float = 0.9,
    current: bool = False,
) -> SlidingStableStep:
    """The stable step of the tows, the membrane and the tie (collective; see the module
    docstring). ``mass``: :class:`SlidingMass` or :class:`SlidingSelectiveMass`;
    ``current``: the membrane's estimate at the current ``system.u``."""
    densities = densities or Densities()
    if not 0.0 < safety <= 1.0:
        raise InputError("safety", f"{safety:g} must be in (0, 1]")
    comm = system.Vs.mesh.comm
    fixed_s, _ = _prescribed_blocks(system)
    dt_t = _tow_steps(system, mass, densities)
    dt_m = _membrane_steps(system, mass, fixed_s, current)
    dt_n = _tie_steps(system, mass)

    def smallest(a):
        return comm.allreduce(float(a.min()) if a.size else math.inf, op=MPI.MIN)

    return SlidingStableStep(
        tow=smallest(dt_t), membrane=smallest(dt_m), safety=safety, tie=smallest(dt_n)
    )


def tie_limit(system, mass) -> float:
    """min over the free tow nodes of 2 √(m_t / κ) (s): the tie's step with a rigid,
    infinitely heavy membrane, the largest any membrane mass can give (collective)."""
    _, fixed_t = _prescribed_blocks(system)
    kappa = _tie_stiffness(system)
    m_t = mass.tow_function.x.array[0::3]
    n = system.Vt.dofmap.index_map.size_local
    free = ~fixed_t[:n] & (kappa[:n] > 0)
    dt = 2.0 * np.sqrt(m_t[:n][free] / kappa[:n][free])
    comm = system.Vs.mesh.comm
    return comm.allreduce(float(dt.min()) if dt.size else math.inf, op=MPI.MIN)


def sliding_auto_target(system, mass, safety: float = 0.9) -> float:
    """The default target step (s): ``SLIDING_AUTO`` · safety · :func:`tie_limit`."""
    return SLIDING_AUTO * safety * tie_limit(system, mass)


def sliding_mass_scale(
    system,
    mass: SlidingMass,
    target_dt: float,
    densities: Densities | None = None,
    safety: float = 0.9,
    scale_tows: bool = False,
) -> SlidingMass:
    """A new :class:`SlidingMass` whose tie and membrane steps times ``safety`` are at
    least ``target_dt`` (s); with ``scale_tows`` the tows' axial steps too (their density
    raised per segment; without, the selective mass is expected to handle them). See the
    module docstring. Collective."""
    densities = densities or Densities()
    positive("target_step", target_dt, "s")
    comm = system.Vs.mesh.comm
    need = target_dt / safety
    w2 = (2.0 / need) ** 2
    fixed_s, fixed_t = _prescribed_blocks(system)
    # tows: axial density scaling (optional), then the tie's own floor on m_t
    L, blocks_t = _tow_cells(system)
    scale = mass.tow_scale.copy()
    m_t = fem.Function(system.Vt, name="tow_mass")
    m_t.x.array[:] = mass.tow_function.x.array
    if scale_tows:
        dt_t = _tow_steps(system, mass, densities)
        scale = mass.tow_scale * np.maximum(1.0, (need / dt_t) ** 2)
        extra_cell = (scale - mass.tow_scale) * densities.fibre * system.tow.section.area * L
        add = fem.Function(system.Vt)
        for k in range(2):
            for c in range(3):
                np.add.at(add.x.array, 3 * blocks_t[:, k] + c, 0.5 * extra_cell)
        add.x.scatter_reverse(la.InsertMode.add)
        add.x.scatter_forward()
        m_t.x.array[:] += add.x.array
    kappa = _tie_stiffness(system)
    mt = m_t.x.array[0::3]
    floor_t = np.where(fixed_t, 0.0, 2.0 * kappa / w2)
    raise_t = np.maximum(0.0, floor_t - mt)
    for c in range(3):
        m_t.x.array[c::3] += raise_t
    added_tow = _sum_owned(m_t) - _sum_owned(mass.tow_function)
    # the membrane's own step: areal mass D t₀ (need / ℓ)², the largest of the node's quads
    _, ell, blocks_s = _membrane_cells(system)
    a = _tributary_area(system)
    D = membrane_wave_modulus(system.medium.params) * system.medium.params.thickness
    req = np.zeros(len(a))
    for k in range(4):
        np.maximum.at(req, blocks_s[:, k], D * (need / ell) ** 2)
    own = fem.Function(system.Vs)
    own.x.array[0::3] = req
    vec = own.x.petsc_vec
    vec.ghostUpdate(addv=PETSc.InsertMode.MAX_VALUES, mode=PETSc.ScatterMode.REVERSE)
    own.x.scatter_forward()
    req_own = own.x.array[0::3] * a
    # the tie: κ / (ω_t² − ω_m² − κ / m_t) at the membrane nodes (by Pᵀ), ω_m² the
    # membrane's own frequency at the node with that mass (a few fixed-point passes: it
    # only falls as m_s grows)
    mt = m_t.x.array[0::3]
    inv_t = _inverse(mt, fixed_t)
    m_s = fem.Function(system.Vs, name="membrane_mass")
    base = mass.function.x.array[0::3].copy()
    w2_m = np.zeros(len(kappa))
    state = _MassView(m_s)
    for _ in range(3):
        room = np.maximum(w2 - w2_m - kappa * inv_t, 0.25 * w2)
        req_t = fem.Function(system.Vt)
        req_t.x.array[0::3] = kappa / room
        req_s = fem.Function(system.Vs)
        system.P.multTranspose(req_t.x.petsc_vec, req_s.x.petsc_vec)
        req_s.x.scatter_forward()
        target = np.where(fixed_s, 0.0, np.maximum(req_s.x.array[0::3], req_own))
        for c in range(3):
            m_s.x.array[c::3] = np.maximum(base, target)
        w2_m = _membrane_w2_at_tows(system, state, fixed_s)
    raise_s = m_s.x.array[0::3] - base
    ns_own = system.Vs.dofmap.index_map.size_local
    added_membrane = comm.allreduce(float(raise_s[:ns_own].sum()))
    return SlidingMass(
        function=m_s,
        tow_function=m_t,
        tow=mass.tow,
        medium=mass.medium,
        tow_scale=scale,
        added_membrane=mass.added_membrane + added_membrane,
        added_tow=mass.added_tow + added_tow,
    )


@dataclass
class _MassView:
    """A membrane mass function seen as a mass (for the membrane's own step)."""

    function: fem.Function


class SlidingSelectiveMass(SelectiveMass):
    """:class:`.explicit.SelectiveMass` on the tow block of the sliding system: M_t =
    diag(m_t) + A with A the mass on each segment's axial stretching (assembled on the tow
    space, re-assembled with the tows' current direction by :meth:`update`); the membrane
    block keeps its lumped mass. ``lumped`` is a :class:`SlidingMass`."""

    def _assemble(self):
        A = fem_petsc.assemble_matrix(self._form)
        A.assemble()
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        A.setDiagonal(self.lumped.tow_function.x.petsc_vec, addv=PETSc.InsertMode.ADD_VALUES)
        A.assemble()
        if self.matrix is not None:
            self.matrix.destroy()
        self.matrix = A

    @property
    def tow_function(self) -> fem.Function:
        return self.lumped.tow_function

    def operator(self, pdofs, p_rate):
        return _SlidingSelectiveOperator(self, pdofs, p_rate)


class _SlidingSelectiveOperator:
    """M a = −f with a prescribed: the membrane block diagonally, the tow block by a
    Cholesky factorisation of M_t with the prescribed rows and columns replaced by the
    identity."""

    def __init__(self, mass: SlidingSelectiveMass, pdofs: np.ndarray, p_rate: np.ndarray):
        system = mass.system
        m = mass.owned
        free = np.ones(len(m), bool)
        free[pdofs] = False
        if np.any(m[free] <= 0.0):
            raise ExplicitError(
                "a free dof has no mass: give the medium a density > 0 or use mass scaling"
            )
        ns = system.ns
        self.ns = ns
        self.mass = mass
        self.free, self.pdofs, self.p_rate = free, pdofs, p_rate
        on_s = pdofs < ns
        self.p_s, self.rate_s = pdofs[on_s], p_rate[on_s]
        self.p_t, self.rate_t = pdofs[~on_s] - ns, p_rate[~on_s]
        self.m_s = m[:ns].copy()
        self.minv_s = np.where(free[:ns], 1.0 / np.where(self.m_s > 0, self.m_s, 1.0), 0.0)
        r0 = system.Vt.dofmap.index_map.local_range[0] * 3
        self._chol = _ConstrainedCholesky((self.p_t + r0).astype(PETSc.IntType))
        self._e_rate = np.zeros(len(m) - ns)
        self._e_rate[self.p_t] = self.rate_t
        self._factorise()

    def _factorise(self):
        self._chol.factorise(self.mass.matrix)
        self.w_rate = self._times_t(self._e_rate)

    def refresh(self) -> float:
        lag = self.mass.update()
        self._factorise()
        return lag

    def _times_t(self, x_t: np.ndarray) -> np.ndarray:
        return self._chol.times(self.mass.matrix, x_t)

    def accel(self, f: np.ndarray, ddlam: float) -> np.ndarray:
        ns = self.ns
        a = np.empty(len(f))
        a[:ns] = -self.minv_s * f[:ns]
        a[self.p_s] = ddlam * self.rate_s
        rhs = self._chol.rhs.array
        rhs[:] = -f[ns:] - ddlam * self.w_rate
        rhs[self.p_t] = ddlam * self.rate_t
        a[ns:] = self._chol.solve()
        return a

    def times(self, x: np.ndarray) -> np.ndarray:
        ns = self.ns
        out = np.empty(len(x))
        out[:ns] = self.m_s * x[:ns]
        out[ns:] = self._times_t(x[ns:])
        return out

    def reaction(self, a: np.ndarray, f: np.ndarray) -> np.ndarray:
        return self.times(a)[self.pdofs] + f[self.pdofs]

    def destroy(self):
        self._chol.destroy()


# --- the integrator ---------------------------------------------------------------------


class SlidingCentralDifference(CentralDifference):
    """:class:`.explicit.CentralDifference` on the sliding system's unknowns
    [membrane | tows], with its prescribed rows (membrane and tow Dirichlet data)."""

    @staticmethod
    def _layout(system):
        rows, offset, rate = _bc_rows(system)
        return system.ns + system.nt, rows, offset, rate

    @staticmethod
    def _unknowns(system) -> PETSc.Vec:
        return system.create_vector()


# --- set-up of a case ---------------------------------------------------------------------


def sliding_setup(system, densities: Densities, safety: float, mass_scaling, selective_mass):
    """The explicit solver's pieces for a sliding system with its Dirichlet data set:
    ``(stable_time_step function, physical StableStep, mass, integrator class, targets)``.

    ``mass_scaling``, ``selective_mass``: target steps (s), ``"auto"``
    (:func:`sliding_auto_target`) or None, as for the thesis formulation. Scaling: the
    tows' density, the tie and the membrane to the target; selective: the tie and the
    membrane scaled to the target, the tows' axial modes slowed by the selective mass;
    neither: the physical lumped mass (the step is then the tie's, the tows' or the
    membrane's). Collective."""
    physical = sliding_lumped_mass(system, densities)
    physical_step = sliding_stable_time_step(system, physical, densities, safety)
    auto = None
    if "auto" in (mass_scaling, selective_mass):
        auto = sliding_auto_target(system, physical, safety)
    mass_scaling = auto if mass_scaling == "auto" else mass_scaling
    selective_mass = auto if selective_mass == "auto" else selective_mass
    mass = physical
    if mass_scaling is not None:
        mass = sliding_mass_scale(system, mass, mass_scaling, densities, safety, scale_tows=True)
    if selective_mass is not None:
        mass = sliding_mass_scale(system, mass, selective_mass, densities, safety)
        mass = SlidingSelectiveMass(system, mass, selective_mass, densities, safety)
    targets = [float(t) for t in (mass_scaling, selective_mass) if t is not None]
    return sliding_stable_time_step, physical_step, mass, SlidingCentralDifference, targets
