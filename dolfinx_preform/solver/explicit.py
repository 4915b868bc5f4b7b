"""Explicit central-difference (velocity-Verlet) dynamics of the coupled truss + membrane
system: the reference solver the thesis ran in LS-DYNA (BRIEF §4, "implicit vs explicit").

Equations of motion on the membrane P1 dofs (the unknowns of :class:`.system.CoupledSystem`;
the tows follow as u_t = P u_s):

    M ü + α M u̇ + f(u) = r,        f = F_s + Pᵀ F_t  (internal force, lbf),

M the lumped mass, α the mass-proportional damping (1/s), r the reactions at the
prescribed dofs. Only the internal force is needed (``assemble_unconstrained_residual``),
never a Jacobian.

**Mass** (:func:`lumped_mass`, row-sum lumping, exact for P1): the tows' line density
ρ_f · A_tow lumped to the tow nodes (half a segment to each end) and pulled back to the
membrane dofs with Pᵀ, plus the membrane's areal density ρ_m · t₀ lumped to its nodes.
The material data (S-2 glass; inch-lbf-s, so mass is in lbf·s²/in = lbm / 386.09):

* fibre density 2.46 g/cm³ = 0.0889 lbm/in³ → ρ_f = 2.3026e-4 lbf·s²/in⁴
  (:data:`S2_GLASS_DENSITY`); with the default elliptical tow section A = 2.639e-3 in²
  the tow line density is 6.077e-7 lbf·s²/in²;
* the transition medium is fictitious (the gaps between the tows, whose mass is already
  in the tows): it gets a small density, 1 % of the fibre's (:data:`MEDIUM_DENSITY`,
  2.3026e-6 lbf·s²/in⁴; about 0.7 % of the tows' areal mass at cell 1/6 in), so that
  the few nodes on no tow (two corners of the checkerboard) still have a mass. Zero is
  allowed only if every free node lies on a tow or mass scaling fills the gap.

**Stable time step** (:func:`stable_time_step`), element by element:

* tow segment of reference length L: dt ≤ L / c, c = √(E / ρ), ρ the segment's density
  after mass scaling (the 2-node truss with half its mass at each end has ω = 2c / L);
  at cell 1/6 in (L = 0.2357 in, E = 1e7 psi) c = 2.084e5 in/s and dt = 1.131e-6 s;
* membrane quad: dt ≤ ℓ / c with ℓ = A / (longest side) (LS-DYNA's shell length: h for a
  square of side h) and c = √(D_max · t₀ / μ), D_max = max over the three stages of
  max(E_k / (1 − ν_k²), capa · G) (the P- or shear-wave modulus of the stiffest stage,
  208.8 psi for stage 3), μ the smallest areal mass m_i / a_i of the quad's nodes (its
  lumped mass over its tributary area, tows included). At cell 1/6 in this is ~2e-4 s,
  two hundred times the tows' step: the tows control;
* dt = safety · min over all elements (safety 0.9 by default).

Checked in the tests against the largest eigenvalue of K φ = ω² M φ (K the assembled
tangent): the tows' estimate is 0.995 of the exact 2 / ω_max, the membrane's 0.68-0.96
(stiffest stage everywhere). ``current=True`` also divides each quad's step by the square
root of the stiffening of the Hencky law under compression, (1 − ln λ) / λ² at its
smaller principal stretch λ (:func:`compression_factor`; checked at λ = 0.5 and under
shear): the explicit case re-evaluates it every check, so the step shrinks as the
central zone jams.

**Mass scaling** (:func:`mass_scale`) to a target step: every element whose safety ·
dt_e is below the target gets its density raised by (target / (safety · dt_e))² (the
tows: added mass (s − 1) ρ A L, half at each end), then membrane nodes whose areal mass
is still too low for the target are raised to it. The added-mass ratio is reported. On a
uniform checkerboard all tow segments are alike, so this adds the same relative mass
everywhere: for a rate-independent material that is a change of time scale
(t → t √(1 + ratio); exact if the medium has no mass, tested), i.e. the same as a longer
loading time with the unscaled mass, and the number of steps a quasi-static run needs
does not change. It buys nothing here that a shorter loading time does not.

What does: **selective mass** on the tows (:class:`SelectiveMass`). The stable step is
that of the tows' axial vibration (~1e-6 s), while the motion of a bias test is the
trellising of nearly inextensible tows held by a membrane of 10-190 psi; kinetic energy
below 5 % of the internal work needs a loading time of ~1.5 s at cell 2/3 in and ~3 s at
cell 1/6 in (K / W_int ≈ 806 / (ω₁ T)² at 10 % of a quintic ramp, ω₁ ≈ 90 rad/s at cell
2/3), i.e. 4e5 to 3e6 steps of the lumped mass. Mass on the stretching of each tow
segment only (none on translations and rotations) slows the axial modes down to the
membrane's step (~1e-4 s) and leaves the trellising alone: 50-100 times fewer steps for
the same quasi-static quality, at the price of a sparse Cholesky solve per step.

**Time integration** (:class:`CentralDifference`): velocity Verlet (kick-drift-kick),
identical to the central-difference / leapfrog scheme for a constant step, with the
damping term by the trapezoidal rule (Crank-Nicolson: the same as the centred-damping
leapfrog; still explicit since the damping is proportional to M). With
aₙ = M⁻¹(−fₙ) on the free dofs:

    v* = (1 − α dt/2) vₙ + dt/2 aₙ,      uₙ₊₁ = uₙ + dt v*,
    vₙ₊₁ = (v* + dt/2 aₙ₊₁) / (1 + α dt/2).

Prescribed dofs follow the load factor λ(t) exactly (values offset + λ rate of the
system's Dirichlet data; velocity λ̇ rate; acceleration λ̈ rate). :class:`SmoothRamp`
gives λ(t) = λ_end · s(t / T) with s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, so velocities and
accelerations start and end at zero. A step may be shortened to land on an output time.

**History** of the transition medium: ``medium.commit()`` every ``commit_every`` steps.
The trial stress between commits is the medium's step from the last commit (see
:meth:`..materials.transition_medium.TransitionMedium.stress_voigt`), so while the stage
does not change the result does not depend on ``commit_every`` (the law is then linear in
the Hencky strain: path-independent; round-off only, 2e-8 measured). With the default
``solver.stage_rule = "path"`` a stage switch between commits happens at the threshold
(0.05 % of the force for 5 steps of 2e-4 s, 0.03 % for 25, thresholds lowered so that the
stages switch early); with ``"step"`` the stage is picked at a commit, so
``commit_every`` delays a switch by up to that many steps, a first-order effect (0.9 %
for 5 steps, 4.5 % for 25).

**Energies** (lbf·in), accumulated on each rank and reduced on request:
internal W_int = Σ ½ (fₙ + fₙ₊₁) · Δu (work of the internal forces, all dofs), external
W_ext = Σ ½ (rₙ + rₙ₊₁) · Δu at the prescribed dofs with the reaction r = M ü + α M v_r + f
there, kinetic K = ½ vᵀ M v, damping D = Σ α (M v̄_r) · Δu (v̄_r the step's mean velocity
relative to the clamps' motion, :meth:`CentralDifference.step`), and with the selective
mass R = Σ ½ vᵀ (M_new − M_old) v, the kinetic energy its refreshes add without work
(measured on the reduced drape at mass scale 0.01: 98 % of its 1.1 % gap, 6.5e-4 left
once booked; at the drape reference's 1e-4 it is not what is left). Balance:
W_ext = W_int + (K − K₀) + D − R up to the scheme's O(dt²) error (the leapfrog conserves
½ v₋ᵀ M v₊ + U exactly for a linear system,
:meth:`CentralDifference.staggered_kinetic_energy`).

The sliding-tow system (tows with their own unknowns, tied to the membrane) has its own
mass, tie-aware stable step and membrane mass scaling in :mod:`.explicit_sliding`, on this
integrator.

Units: inch, lbf, s, psi; mass lbf·s²/in.
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import ufl
from mpi4py import MPI

from .. import compat
from ..checks import finite, positive
from ..exceptions import InputError, PreformError

from petsc4py import PETSc  # isort: skip
import dolfinx.fem as fem  # isort: skip
import dolfinx.fem.petsc as fem_petsc  # isort: skip
import dolfinx.la as la  # isort: skip

__all__ = [
    "GRAVITY",
    "LAG_TARGET",
    "MAX_REFRESH_INTERVAL",
    "MEDIUM_DENSITY",
    "S2_GLASS_DENSITY",
    "S2_GLASS_DENSITY_LBM",
    "CentralDifference",
    "Densities",
    "Energies",
    "ExplicitError",
    "LumpedMass",
    "SelectiveMass",
    "SmoothRamp",
    "StableStep",
    "compression_factor",
    "lumped_mass",
    "mass_scale",
    "membrane_wave_modulus",
    "smooth_step",
    "stable_time_step",
]

log = logging.getLogger(__name__)

#: Standard gravity (in/s²): 1 lbm weighs 1 lbf, so 1 lbm = 1/386.09 lbf·s²/in.
GRAVITY = 386.09
#: S-2 glass fibre density, 2.46 g/cm³ (lbm/in³).
S2_GLASS_DENSITY_LBM = 0.0889
#: The same in the inch-lbf-s system (lbf·s²/in⁴): 2.3026e-4.
S2_GLASS_DENSITY = S2_GLASS_DENSITY_LBM / GRAVITY
#: Density given to the fictitious transition medium: 1 % of the fibre's (lbf·s²/in⁴).
MEDIUM_DENSITY = 0.01 * S2_GLASS_DENSITY


class ExplicitError(PreformError):
    """The explicit solver cannot run (a free node without mass, a bad state)."""


@dataclass(frozen=True, slots=True)
class Densities:
    """Mass densities (lbf·s²/in⁴) of the tows' fibre and of the transition medium."""

    fibre: float = S2_GLASS_DENSITY  # lbf·s²/in⁴
    medium: float = MEDIUM_DENSITY  # lbf·s²/in⁴ (fictitious)

    def __post_init__(self):
        positive("densities.fibre", self.fibre, "lbf·s²/in⁴")
        if finite("densities.medium", self.medium) < 0.0:
            raise InputError("densities.medium", f"{self.medium:g} lbf·s²/in⁴ must be >= 0")


# --- loading ------------------------------------------------------------------------------


def smooth_step(tau):
    """(s, s', s'') of s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on [0, 1] (clamped outside)."""
    t = np.clip(tau, 0.0, 1.0)
    s = t**3 * (10.0 + t * (-15.0 + 6.0 * t))
    ds = 30.0 * t**2 * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


@dataclass(frozen=True, slots=True)
class SmoothRamp:
    """Load factor λ(t) = end · s(t / duration), s the quintic smooth step (s).

    ``end`` is in load units (elongation for the bias case), ``duration`` in s.
    """

    end: float
    duration: float  # s

    def __post_init__(self):
        finite("ramp.end", self.end)
        positive("loading_time", self.duration, "s")

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(λ, dλ/dt, d²λ/dt²) at time t."""
        s, ds, dds = smooth_step(t / self.duration)
        T = self.duration
        return float(self.end * s), float(self.end * ds / T), float(self.end * dds / T**2)

    def time_at(self, load: float) -> float:
        """The time at which λ(t) = load (bisection; s is increasing on [0, 1])."""
        if self.end == 0.0:
            return 0.0
        target = min(max(load / self.end, 0.0), 1.0)
        lo, hi = 0.0, 1.0
        for _ in range(64):
            mid = 0.5 * (lo + hi)
            if smooth_step(mid)[0] < target:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi) * self.duration


# --- mass -------------------------------------------------------------------------------


@dataclass
class LumpedMass:
    """Lumped mass on the membrane dofs and its parts (lbf·s²/in, per direction).

    Attributes:
        function: the mass per dof as a membrane P1 vector function (ghosts updated).
        tow, medium: physical mass of the tows and of the transition medium.
        added: mass added by mass scaling.
        tow_scale: density factor (≥ 1) of each owned tow cell.
    """

    function: fem.Function
    tow: float
    medium: float
    added: float = 0.0
    tow_scale: np.ndarray | None = None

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
        """Mass of the owned dofs (a view)."""
        V = self.function.function_space
        return self.function.x.array[: V.dofmap.index_map.size_local * 3]

    def operator(self, pdofs: np.ndarray, p_rate: np.ndarray):
        """M⁻¹ / M with the prescribed dofs ``pdofs`` (owned) moving at ``p_rate`` · λ̈."""
        return _DiagonalOperator(self.owned.copy(), pdofs, p_rate)

    def destroy(self):
        pass


def _sum_owned(f: fem.Function) -> float:
    """Global sum of one component of an owned P1 vector (mass per direction)."""
    V = f.function_space
    n = V.dofmap.index_map.size_local * 3
    return V.mesh.comm.allreduce(float(f.x.array[:n:3].sum()))


def _assemble_lumped(V, density: float, dx) -> fem.Function:
    """Row-sum lumping: ∫ density · φ_i for every dof (all components)."""
    v = ufl.TestFunction(V)
    form = fem.form(density * ufl.inner(ufl.as_vector([1.0, 1.0, 1.0]), v) * dx)
    out = fem.Function(V)
    vec = fem_petsc.assemble_vector(form)
    vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    n = V.dofmap.index_map.size_local * 3
    out.x.array[:n] = vec.array_r[:n]
    out.x.scatter_forward()
    vec.destroy()
    return out


def _pull_back(system, f_t: fem.Function) -> fem.Function:
    """Pᵀ f_t as a membrane function (owned from the product, ghosts scattered)."""
    out = fem.Function(system.Vs)
    system.P.multTranspose(f_t.x.petsc_vec, out.x.petsc_vec)
    out.x.scatter_forward()
    return out


def lumped_mass(system, densities: Densities | None = None) -> LumpedMass:
    """The lumped mass of the tows (ρ_f A per unit reference length) and the medium
    (ρ_m t₀ per unit reference area), on the membrane dofs."""
    densities = densities or Densities()
    line = densities.fibre * system.tow.section.area  # lbf·s²/in²
    areal = densities.medium * system.medium.params.thickness  # lbf·s²/in³
    dx_t = ufl.Measure("dx", domain=system.preform.tows, metadata={"quadrature_degree": 1})
    dx_s = ufl.Measure("dx", domain=system.preform.membrane, metadata={"quadrature_degree": 2})
    m_t = _assemble_lumped(system.Vt, line, dx_t)
    m_tow = _pull_back(system, m_t)
    m = fem.Function(system.Vs, name="lumped_mass")
    if areal > 0.0:
        m_med = _assemble_lumped(system.Vs, areal, dx_s)
        m.x.array[:] = m_tow.x.array + m_med.x.array
        medium = _sum_owned(m_med)
    else:
        m.x.array[:] = m_tow.x.array
        medium = 0.0
    n_cells = system.preform.tows.topology.index_map(1).size_local
    return LumpedMass(
        function=m,
        tow=_sum_owned(m_tow),
        medium=medium,
        tow_scale=np.ones(n_cells),
    )


# --- element data and the stable time step -----------------------------------------------


def membrane_wave_modulus(params) -> float:
    """D_max (psi): the largest of E_k / (1 − ν_k²) over the stages and capa · G."""
    stages = ((params.E1, params.nu1), (params.E2, params.nu2), (params.E3, params.nu3))
    return max(*(E / (1.0 - nu**2) for E, nu in stages), params.capa * params.G)


#: Reference-geometry data per system (cell lengths, areas, tributary areas): computed once.
_GEOMETRY: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _cached(system, key, make):
    data = _GEOMETRY.setdefault(system, {})
    if key not in data:
        data[key] = make()
    return data[key]


def _tow_cells(system):
    """Owned tow cells: reference lengths (in) and their two dof blocks (local)."""
    return _cached(system, "tow_cells", lambda: _tow_cells_uncached(system))


def _tow_cells_uncached(system):
    mesh = system.preform.tows
    n = mesh.topology.index_map(1).size_local
    X = mesh.geometry.x[compat.geometry_dofmap(mesh)[:n]]
    L = np.linalg.norm(X[:, 1] - X[:, 0], axis=1)
    return L, system.Vt.dofmap.list[:n]


def _membrane_cells(system):
    """Owned membrane cells: area (in²), characteristic length A / longest side (in),
    dof blocks (local)."""
    return _cached(system, "membrane_cells", lambda: _membrane_cells_uncached(system))


def _membrane_cells_uncached(system):
    mesh = system.preform.membrane
    n = mesh.topology.index_map(2).size_local
    X = mesh.geometry.x[compat.geometry_dofmap(mesh)[:n]]  # v0 v1 v2 v3 (v0-v3 diagonal)
    d1, d2 = X[:, 3] - X[:, 0], X[:, 2] - X[:, 1]
    area = 0.5 * np.linalg.norm(np.cross(d1, d2), axis=1)
    ring = X[:, [0, 1, 3, 2]]
    sides = np.linalg.norm(np.roll(ring, -1, axis=1) - ring, axis=2)
    ell = area / sides.max(axis=1) if n else np.empty(0)
    return area, ell, system.Vs.dofmap.list[:n]


def _tributary_area(system) -> np.ndarray:
    """∫ φ_i dA per node block (local, ghosts updated), in²."""
    return _cached(system, "tributary_area", lambda: _tributary_area_uncached(system))


def _tributary_area_uncached(system) -> np.ndarray:
    dx_s = ufl.Measure("dx", domain=system.preform.membrane, metadata={"quadrature_degree": 2})
    return _assemble_lumped(system.Vs, 1.0, dx_s).x.array[0::3].copy()


@dataclass(frozen=True)
class StableStep:
    """Critical time steps (s) of the tows and of the membrane, and the step used.

    ``tow``, ``membrane``: smallest element step L / c over the tow segments and the
    membrane quads; ``dt`` = safety · min of the two.
    """

    tow: float  # s
    membrane: float  # s
    safety: float

    @property
    def critical(self) -> float:
        return min(self.tow, self.membrane)

    @property
    def dt(self) -> float:
        return self.safety * self.critical

    @property
    def controlling(self) -> str:
        return "tows" if self.tow <= self.membrane else "membrane"

    def as_dict(self) -> dict[str, float | str]:
        return {
            "tow_s": self.tow,
            "membrane_s": self.membrane,
            "safety": self.safety,
            "dt_s": self.dt,
            "controlling": self.controlling,
        }


def _tow_steps(system, mass, densities: Densities) -> np.ndarray:
    """Per owned tow segment: 2 / ω_e, ω_e² = 2k / (m_e + 2μ_e), k = EA / L, m_e = ρ A L / 2
    (each end's own share), μ_e the selective mass (0 without); = L / c for μ_e = 0."""
    L, _ = _tow_cells(system)
    sec = system.tow.section
    m_e = 0.5 * densities.fibre * mass.tow_scale * sec.area * L
    mu = getattr(mass, "mu", None)
    mu = np.zeros_like(L) if mu is None else mu
    k = sec.EA / L
    return 2.0 * np.sqrt((m_e + 2.0 * mu) / (2.0 * k))


def compression_factor(stretch):
    """Stiffening of the Hencky law under compression: W''(λ) / W''(1) = (1 − ln λ) / λ²
    for W = ½ D (ln λ)² per reference volume (1D), at least 1 (6.8 at λ = 0.5)."""
    lam = np.asarray(stretch, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = (1.0 - np.log(lam)) / lam**2
    return np.where(lam > 0, np.maximum(f, 1.0), np.inf)


def _smallest_stretch(system) -> np.ndarray:
    """Per owned quad: the smaller principal stretch of the map of its two diagonals
    (the quad's mean in-plane deformation), from the current displacement ``system.u``."""
    mesh = system.preform.membrane
    n = mesh.topology.index_map(2).size_local
    X = mesh.geometry.x[compat.geometry_dofmap(mesh)[:n]]
    V = system.Vs
    x = X + system.u.x.array.reshape(-1, 3)[V.dofmap.list[:n]]
    G = np.stack([X[:, 3] - X[:, 0], X[:, 2] - X[:, 1]], axis=2)  # (n, 3, 2)
    g = np.stack([x[:, 3] - x[:, 0], x[:, 2] - x[:, 1]], axis=2)
    A = np.einsum("nij,nik->njk", G, G)  # reference Gram matrix
    B = np.einsum("nij,nik->njk", g, g)  # current Gram matrix
    # λ² are the roots of det(B − λ² A) = 0
    a = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    b = -(A[:, 0, 0] * B[:, 1, 1] + A[:, 1, 1] * B[:, 0, 0] - 2.0 * A[:, 0, 1] * B[:, 0, 1])
    c = B[:, 0, 0] * B[:, 1, 1] - B[:, 0, 1] * B[:, 1, 0]
    disc = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
    lam2 = (-b - disc) / (2.0 * a)
    return np.sqrt(np.maximum(lam2, 0.0))


def _membrane_steps(
    system, mass, prescribed_blocks: np.ndarray, current: bool = False
) -> np.ndarray:
    """Per owned quad: ℓ / √(D_max t₀ / μ), μ the smallest nodal areal mass among the
    quad's nodes that are not fully prescribed (a fully prescribed node does not move);
    ``current``: divided by √(compression factor) of the quad's smallest stretch."""
    _, ell, blocks = _membrane_cells(system)
    a = _tributary_area(system)
    m = mass.function.x.array[0::3]
    mu = np.where(a > 0, m / np.where(a > 0, a, 1.0), np.inf)
    mu = np.where(prescribed_blocks, np.inf, mu)
    mu_e = mu[blocks].min(axis=1) if len(blocks) else np.empty(0)
    D = membrane_wave_modulus(system.medium.params) * system.medium.params.thickness
    with np.errstate(divide="ignore"):
        dt = np.where(mu_e > 0, ell * np.sqrt(mu_e / D), 0.0)
    if current and len(dt):
        dt = dt / np.sqrt(compression_factor(_smallest_stretch(system)))
    return dt


def _prescribed_blocks(system) -> np.ndarray:
    """Node blocks (local) whose three dofs are all prescribed."""
    V = system.Vs
    n_blocks = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
    count = np.zeros(3 * n_blocks, bool)
    for b in system.bcs:
        count[b.dofs] = True
    return count.reshape(-1, 3).all(axis=1)


def stable_time_step(
    system,
    mass,
    densities: Densities | None = None,
    safety: float = 0.9,
    current: bool = False,
) -> StableStep:
    """The stable step of the tows and of the membrane (collective; see the module doc).

    ``mass``: :class:`LumpedMass` or :class:`SelectiveMass`. ``current``: the membrane
    estimate for the current displacement ``system.u`` (each quad's step divided by the
    square root of :func:`compression_factor` of its smallest stretch).
    """
    densities = densities or Densities()
    if not 0.0 < safety <= 1.0:
        raise InputError("safety", f"{safety:g} must be in (0, 1]")
    comm = system.Vs.mesh.comm
    dt_t = _tow_steps(system, mass, densities)
    dt_m = _membrane_steps(system, mass, _prescribed_blocks(system), current)
    tow = comm.allreduce(float(dt_t.min()) if dt_t.size else math.inf, op=MPI.MIN)
    mem = comm.allreduce(float(dt_m.min()) if dt_m.size else math.inf, op=MPI.MIN)
    return StableStep(tow=tow, membrane=mem, safety=safety)


def mass_scale(
    system,
    mass: LumpedMass,
    target_dt: float,
    densities: Densities | None = None,
    safety: float = 0.9,
) -> LumpedMass:
    """A new lumped mass whose stable step times ``safety`` is at least ``target_dt`` (s).

    Tow segments: density times (target / (safety · dt_e))² where that is > 1, the added
    mass (s − 1) ρ A L split between the two ends. Membrane: nodes of quads whose step is
    still too short get the areal mass D_max t₀ (target / (safety ℓ))² (largest over the
    node's quads). Collective.
    """
    densities = densities or Densities()
    positive("mass_scaling", target_dt, "s")
    comm = system.Vs.mesh.comm
    need = target_dt / safety
    # tows
    L, blocks_t = _tow_cells(system)
    dt_t = _tow_steps(system, mass, densities)
    scale = mass.tow_scale * np.maximum(1.0, (need / dt_t) ** 2)
    extra_cell = (scale - mass.tow_scale) * densities.fibre * system.tow.section.area * L
    add_t = fem.Function(system.Vt)
    for k in range(2):
        for c in range(3):
            np.add.at(add_t.x.array, 3 * blocks_t[:, k] + c, 0.5 * extra_cell)
    add_t.x.scatter_reverse(la.InsertMode.add)
    add_t.x.scatter_forward()
    add_s = _pull_back(system, add_t)
    m = fem.Function(system.Vs, name="lumped_mass")
    m.x.array[:] = mass.function.x.array + add_s.x.array
    # membrane: raise the nodal areal mass where a quad is still too fast
    _, ell, blocks_s = _membrane_cells(system)
    a = _tributary_area(system)
    D = membrane_wave_modulus(system.medium.params) * system.medium.params.thickness
    mu_req_cell = D * (need / ell) ** 2
    mu_req = fem.Function(system.Vs)  # block-wise, stored in the x component
    req = np.zeros(len(a))
    for k in range(4):
        np.maximum.at(req, blocks_s[:, k], mu_req_cell)
    prescribed = _prescribed_blocks(system)
    req = np.where(prescribed, 0.0, req)
    mu_req.x.array[0::3] = req
    vec = mu_req.x.petsc_vec
    vec.ghostUpdate(addv=PETSc.InsertMode.MAX_VALUES, mode=PETSc.ScatterMode.REVERSE)
    mu_req.x.scatter_forward()
    req = mu_req.x.array[0::3]
    add_m = np.maximum(0.0, req * a - m.x.array[0::3])
    for c in range(3):
        m.x.array[c::3] += add_m
    n_owned = system.Vs.dofmap.index_map.size_local
    added_membrane = comm.allreduce(float(add_m[:n_owned].sum()))
    added_tow = _sum_owned(add_s)
    return LumpedMass(
        function=m,
        tow=mass.tow,
        medium=mass.medium,
        added=mass.added + added_tow + added_membrane,
        tow_scale=scale,
    )


class SelectiveMass:
    """Lumped mass plus *selective* mass on the tows' axial relative motion.

    M = diag(m) + Pᵀ A P with, for every tow segment e (unit tangent t̂, reference length
    L), A_e = μ_e [[1, −1], [−1, 1]] ⊗ t̂ t̂ᵀ: mass on the stretching of the segment only.
    A rigid translation of any part gets no extra mass, nor does a rotation of the
    segment (the trellising of the tows, the motion that matters here); the segment's
    axial mode, ω² = 2k / (m_e + 2μ_e) with k = EA / L and m_e = ρ A L / 2, is slowed
    down to 2 · safety / target:

        μ_e = max(0, k / ω_t² − m_e / 2),    ω_t = 2 · safety / target_dt.

    t̂ must follow the tows: with a direction lagging the current one by δθ the axial
    mode's frequency is ω² ≈ (2k / m_e) (1 / (1 + 2μ_e / m_e) + sin² δθ), so a fixed
    reference direction caps the useful factor at 1 / sin² δθ (measured: a run with a
    2400-fold factor blew up at 0.5 % elongation, 0.6° of tow rotation). :meth:`update`
    re-assembles M with the tows' current direction (``system.u_t``); the integrator calls
    it and refactorises at intervals it adapts to keep the lag near
    :data:`LAG_TARGET`. The direction's lag is reported (:attr:`lag`, the largest
    (1 + 2μ_e / m_e) sin² δθ met at an update; the scheme is stable while
    √(1 + lag) < 1 / safety: measured at cell 2/3 to 20 %, fixed intervals of 100 steps
    reached 0.56 and blew up, the adaptive ones stayed below 0.05).

    M is not diagonal: each step solves M a = −f by a sparse Cholesky factorisation of M
    (MUMPS). This is the selective mass scaling of Olovsson, Simonsson and Unosson (2005),
    applied to the tows only. It is not part of the thesis' LS-DYNA model; it makes a
    quasi-static explicit run affordable (see the module docstring).

    Attributes:
        lumped: the diagonal part (a :class:`LumpedMass`).
        mu: μ_e per owned tow cell (lbf·s²/in).
        matrix: M as a PETSc matrix on the membrane dofs.
    """

    def __init__(
        self,
        system,
        lumped: LumpedMass,
        target_dt: float,
        densities: Densities | None = None,
        safety: float = 0.9,
    ):
        densities = densities or Densities()
        positive("selective_mass", target_dt, "s")
        self.lumped = lumped
        self.system = system
        self.target_dt = float(target_dt)
        L, _ = _tow_cells(system)
        sec = system.tow.section
        m_e = 0.5 * densities.fibre * lumped.tow_scale * sec.area * L
        omega = 2.0 * safety / target_dt
        self.mu = np.maximum(0.0, sec.EA / L / omega**2 - 0.5 * m_e)
        self._m_e = m_e
        self._beta = 1.0 + 2.0 * self.mu / m_e
        mesh = system.preform.tows
        D0 = fem.functionspace(mesh, ("DG", 0))
        c = fem.Function(D0)
        n = len(L)
        self._cell_dofs = D0.dofmap.list[:n, 0]
        c.x.array[self._cell_dofs] = self.mu * L  # A_e = (c / L) [[1, −1], [−1, 1]] ⊗ t̂t̂ᵀ
        c.x.scatter_forward()
        self.u_dir = fem.Function(system.Vt)  # the displacement that sets the direction
        J0 = ufl.Jacobian(mesh)
        t0 = ufl.as_vector([J0[i, 0] for i in range(3)])
        t = t0 + ufl.grad(self.u_dir) * t0
        t = t / ufl.sqrt(ufl.dot(t, t))
        du, v = ufl.TrialFunction(system.Vt), ufl.TestFunction(system.Vt)
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 1})
        a = c * ufl.dot(ufl.grad(du) * t0, t) * ufl.dot(ufl.grad(v) * t0, t) / ufl.dot(t0, t0)
        self._form = fem.form(a * dx)
        pts = compat.interpolation_points(D0)
        pts = pts() if callable(pts) else pts
        # cos δθ between the current tangent (of system.u_t) and the mass's direction
        tc = t0 + ufl.grad(system.u_t) * t0
        self._cos = fem.Expression(ufl.dot(tc, t) / ufl.sqrt(ufl.dot(tc, tc)), pts)
        self._cos_f = fem.Function(D0)
        self.lag = 0.0
        self.updates = 0
        self.matrix = None
        self._assemble()

    def _assemble(self):
        A = fem_petsc.assemble_matrix(self._form)
        A.assemble()
        M = A.ptap(self.system.P)
        A.destroy()
        M.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        M.setDiagonal(self.lumped.function.x.petsc_vec, addv=PETSc.InsertMode.ADD_VALUES)
        M.assemble()
        if self.matrix is not None:
            self.matrix.destroy()
        self.matrix = M

    def direction_lag(self) -> float:
        """max (1 + 2μ_e / m_e) sin² δθ over the tows, δθ between the current tow direction
        and the one in M (collective)."""
        self._cos_f.interpolate(self._cos)
        cos = np.clip(self._cos_f.x.array[self._cell_dofs], -1.0, 1.0)
        lag = self._beta * (1.0 - cos**2)
        comm = self.system.Vs.mesh.comm
        return comm.allreduce(float(lag.max()) if lag.size else 0.0, op=MPI.MAX)

    def update(self) -> float:
        """Re-assemble M with the tows' current direction; returns the lag it had
        (collective)."""
        lag = self.direction_lag()
        self.lag = max(self.lag, lag)
        self.u_dir.x.array[:] = self.system.u_t.x.array
        self._assemble()
        self.updates += 1
        return lag

    # the LumpedMass interface (the translational mass is the lumped one)
    @property
    def function(self) -> fem.Function:
        return self.lumped.function

    @property
    def owned(self) -> np.ndarray:
        return self.lumped.owned

    @property
    def tow_scale(self) -> np.ndarray:
        return self.lumped.tow_scale

    @property
    def tow(self) -> float:
        return self.lumped.tow

    @property
    def medium(self) -> float:
        return self.lumped.medium

    @property
    def added(self) -> float:
        return self.lumped.added

    @property
    def physical(self) -> float:
        return self.lumped.physical

    @property
    def total(self) -> float:
        return self.lumped.total

    @property
    def added_ratio(self) -> float:
        return self.lumped.added_ratio

    @property
    def relative_factor(self) -> float:
        """Largest factor on the mass of a segment's axial mode, (m_e + 2μ_e) / m_e."""
        comm = self.system.Vs.mesh.comm
        f = (self._m_e + 2.0 * self.mu) / self._m_e
        return comm.allreduce(float(f.max()) if f.size else 1.0, op=MPI.MAX)

    def operator(self, pdofs, p_rate):
        return _SelectiveOperator(self, pdofs, p_rate)

    def destroy(self):
        self.matrix.destroy()


class _DiagonalOperator:
    """M⁻¹ and M for a diagonal mass; prescribed dofs get their given acceleration."""

    def __init__(self, m: np.ndarray, pdofs: np.ndarray, p_rate: np.ndarray):
        free = np.ones(len(m), bool)
        free[pdofs] = False
        if np.any(m[free] <= 0.0):
            raise ExplicitError(
                "a free dof has no mass: give the medium a density > 0 or use mass scaling"
            )
        self.m = m
        self.free = free
        self.pdofs, self.p_rate = pdofs, p_rate
        self.minv = np.where(free, 1.0 / np.where(m > 0, m, 1.0), 0.0)
        self.m_p = m[pdofs]

    def accel(self, f: np.ndarray, ddlam: float) -> np.ndarray:
        a = -self.minv * f
        a[self.pdofs] = ddlam * self.p_rate
        return a

    def times(self, x: np.ndarray) -> np.ndarray:
        return self.m * x

    def reaction(self, a: np.ndarray, f: np.ndarray) -> np.ndarray:
        return self.m_p * a[self.pdofs] + f[self.pdofs]

    def destroy(self):
        pass


class _ConstrainedCholesky:
    """MUMPS Cholesky of a mass matrix with the global ``rows`` (and their columns)
    replaced by the identity, and products with the unmodified matrix; on owned arrays.
    Shared by the selective-mass operators of both formulations."""

    def __init__(self, rows: np.ndarray):
        self.rows = rows
        self.ksp = self.M_mod = None
        self.rhs = self.sol = self.tmp = None

    def factorise(self, M: PETSc.Mat):
        if self.ksp is not None:
            for obj in (self.ksp, self.M_mod):
                obj.destroy()
        self.M_mod = M.duplicate(copy=True)
        self.M_mod.zeroRowsColumns(self.rows, diag=1.0)
        ksp = PETSc.KSP().create(M.getComm())
        ksp.setOperators(self.M_mod)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("cholesky")
        pc.setFactorSolverType("mumps")
        ksp.setUp()
        self.ksp = ksp
        if self.rhs is None:
            self.rhs, self.sol = self.M_mod.createVecs()
            self.tmp = M.createVecs()[0]

    def solve(self) -> np.ndarray:
        """The solution for the right-hand side in ``self.rhs`` (a read-only view)."""
        self.ksp.solve(self.rhs, self.sol)
        return self.sol.array_r

    def times(self, M: PETSc.Mat, x: np.ndarray) -> np.ndarray:
        """M x (M the unmodified matrix)."""
        self.sol.array[:] = x
        M.mult(self.sol, self.tmp)
        return self.tmp.array_r.copy()

    def destroy(self):
        for obj in (self.ksp, self.M_mod, self.rhs, self.sol, self.tmp):
            obj.destroy()


class _SelectiveOperator:
    """M a = −f on the free dofs with a prescribed, by a Cholesky factorisation of M with
    the prescribed rows and columns replaced by the identity."""

    def __init__(self, mass: SelectiveMass, pdofs: np.ndarray, p_rate: np.ndarray):
        system = mass.system
        m = mass.owned
        free = np.ones(len(m), bool)
        free[pdofs] = False
        if np.any(m[free] <= 0.0):
            raise ExplicitError(
                "a free dof has no mass: give the medium a density > 0 or use mass scaling"
            )
        self.mass = mass
        self.free, self.pdofs, self.p_rate = free, pdofs, p_rate
        r0 = system.Vs.dofmap.index_map.local_range[0] * 3
        self._chol = _ConstrainedCholesky((pdofs + r0).astype(PETSc.IntType))
        self._e_rate = np.zeros(len(m))
        self._e_rate[pdofs] = p_rate
        self._factorise()

    def _factorise(self):
        self._chol.factorise(self.mass.matrix)
        self.w_rate = self.times(self._e_rate)  # M · (rate at the prescribed dofs)

    def refresh(self) -> float:
        """Follow the tows' current direction: re-assemble M and refactorise; returns the
        direction's lag before the update."""
        lag = self.mass.update()
        self._factorise()
        return lag

    def accel(self, f: np.ndarray, ddlam: float) -> np.ndarray:
        rhs = self._chol.rhs.array
        rhs[:] = -f - ddlam * self.w_rate
        rhs[self.pdofs] = ddlam * self.p_rate
        return self._chol.solve().copy()

    def times(self, x: np.ndarray) -> np.ndarray:
        return self._chol.times(self.mass.matrix, x)

    def reaction(self, a: np.ndarray, f: np.ndarray) -> np.ndarray:
        return self.times(a)[self.pdofs] + f[self.pdofs]

    def destroy(self):
        self._chol.destroy()


# --- the integrator -------------------------------------------------------------------


#: Direction lag (1 + 2μ/m) sin² δθ of the selective mass aimed at between refreshes.
LAG_TARGET = 0.02
#: Longest interval (steps) between two refreshes of the selective mass.
MAX_REFRESH_INTERVAL = 200


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a · b without BLAS: with PETSc and MPI in the process, a multithreaded OpenBLAS
    ``ddot`` measured 2 to 8 ms for 14 000 entries (threads contending for the 2 cores),
    einsum's own loop 6 µs."""
    return float(np.einsum("i,i->", a, b))


@dataclass(frozen=True)
class Energies:
    """Energies at a time (lbf·in): kinetic, work of the internal forces, external work
    at the prescribed dofs, damping dissipation; ``refresh``: the kinetic energy the
    selective mass's refreshes added without work (Σ ½ vᵀ (M_new − M_old) v)."""

    kinetic: float
    internal: float
    external: float
    damping: float
    initial_kinetic: float = 0.0
    refresh: float = 0.0

    @property
    def balance_error(self) -> float:
        """|W_ext − W_int − (K − K₀) − D + R| relative to the largest of the terms (R the
        refreshes' kinetic energy jumps)."""
        scale = max(
            abs(self.external),
            abs(self.internal),
            self.kinetic,
            self.initial_kinetic,
            abs(self.damping),
            abs(self.refresh),
        )
        if scale == 0.0:
            return 0.0
        gap = (
            self.external
            - self.internal
            - (self.kinetic - self.initial_kinetic)
            - self.damping
            + self.refresh
        )
        return abs(gap) / scale

    @property
    def kinetic_ratio(self) -> float:
        """K / W_int (inf while W_int <= 0)."""
        return self.kinetic / self.internal if self.internal > 0 else math.inf


class CentralDifference:
    """Velocity-Verlet integration of the coupled system (see the module docstring).

    Args:
        system: :class:`.system.CoupledSystem` with its Dirichlet data set.
        mass: :class:`LumpedMass` (scaled or not) or :class:`SelectiveMass`.
        load: ``t -> (λ, λ̇, λ̈)``, the load factor of the Dirichlet data.
        damping: mass-proportional damping α (1/s), on the free dofs.
        commit_every: commit the medium's history every this many steps.
        refresh_every: with a :class:`SelectiveMass`, re-assemble it with the tows'
            current direction and refactorise after this many steps at first; the
            interval then follows the lag measured at each refresh,
            n ← n √(LAG_TARGET / lag) within [1, MAX_REFRESH_INTERVAL] (the lag grows as
            the square of the rotation since the last update; the scheme stays stable
            while √(1 + lag) < 1 / safety, lag < 0.23 for safety 0.9).

    State on each rank: owned arrays of the displacement (in the PETSc vector ``x``),
    velocity, acceleration, internal force; energies accumulated locally, reduced by
    :meth:`energies`.
    """

    def __init__(
        self,
        system,
        mass,
        load: Callable[[float], tuple[float, float, float]],
        *,
        damping: float = 0.0,
        commit_every: int = 1,
        refresh_every: int = 20,
    ):
        if finite("damping", damping) < 0.0:
            raise InputError("damping", f"{damping:g} 1/s must be >= 0")
        if isinstance(commit_every, bool) or not isinstance(commit_every, int | np.integer):
            raise InputError("commit_every", f"{commit_every!r} must be an integer >= 1")
        if commit_every < 1:
            raise InputError("commit_every", f"{commit_every} must be >= 1")
        if isinstance(refresh_every, bool) or not isinstance(refresh_every, int | np.integer):
            raise InputError("refresh_every", f"{refresh_every!r} must be an integer >= 1")
        if refresh_every < 1:
            raise InputError("refresh_every", f"{refresh_every} must be >= 1")
        self.refresh_every = int(refresh_every)
        self._interval = self.refresh_every
        self._next_refresh = self._interval
        self.system = system
        self.mass = mass
        self.load = load
        self.alpha = float(damping)
        self.commit_every = int(commit_every)
        self.comm = system.Vs.mesh.comm
        n, self.pdofs, self.p_offset, self.p_rate = self._layout(system)
        self.n = n
        self.op = mass.operator(self.pdofs, self.p_rate)
        self.free = self.op.free
        self.x = self._unknowns(system)
        self._F = [self.x.duplicate(), self.x.duplicate()]
        self._k = 0  # index of the current force vector
        self.v = np.zeros(n)
        self.a = np.zeros(n)
        self.t = 0.0
        self.steps = 0
        self._local = np.zeros(4)  # W_int, W_ext, D, R (local sums; R: refresh jumps)
        self._kinetic0 = 0.0
        self._r = np.zeros(len(self.pdofs))
        self._g: np.ndarray | None = None  # the mass-harmonic extension of the rates

    # -- layout of the unknowns (a subclass integrates another system) ---------------
    @staticmethod
    def _layout(system) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """(owned unknowns, prescribed owned dofs, their offsets, their rates)."""
        n = system.n_owned
        # prescribed owned dofs: first occurrence wins, as in CoupledSystem.set_dirichlet
        bcs = system.bcs
        if not bcs:
            return n, np.empty(0, np.int64), np.empty(0), np.empty(0)
        dofs = np.concatenate([b.dofs for b in bcs])
        dofs, first = np.unique(dofs, return_index=True)
        offset = np.concatenate([b.offset for b in bcs])[first]
        rate = np.concatenate([b.rate for b in bcs])[first]
        owned = dofs < n
        return n, dofs[owned].astype(np.int64), offset[owned], rate[owned]

    @staticmethod
    def _unknowns(system) -> PETSc.Vec:
        """A PETSc vector of the system's unknowns (owned layout)."""
        return system.u.x.petsc_vec.duplicate()

    # -- state -----------------------------------------------------------------------
    @property
    def f(self) -> np.ndarray:
        """Internal force at the current state (owned, a view)."""
        return self._F[self._k].array_r

    def _prescribed(self, t):
        lam, dlam, ddlam = self.load(t)
        return self.p_offset + lam * self.p_rate, dlam * self.p_rate, ddlam

    def start(self, t0: float = 0.0, u0: np.ndarray | None = None, v0: np.ndarray | None = None):
        """Initial state at t0: u0, v0 (owned arrays; zero by default) on the free dofs,
        the ramp's values on the prescribed ones. Assembles f(u0); energies restart at 0."""
        self.t = float(t0)
        self.steps = 0
        xa = self.x.array
        xa[:] = 0.0 if u0 is None else u0
        self.v = np.zeros(self.n) if v0 is None else np.array(v0, dtype=float)
        g, dg, ddlam = self._prescribed(self.t)
        xa[self.pdofs] = g
        self.v[self.pdofs] = dg
        self._k = 0
        self.system.assemble_unconstrained_residual(self.x, self._F[0])
        self.a = self.op.accel(self.f, ddlam)
        self._r = self.op.reaction(self.a, self.f)
        self._local[:] = 0.0
        self._kinetic0 = self.comm.allreduce(self._kinetic_local())

    def harmonic_rates(self) -> np.ndarray:
        """g: the prescribed dofs' rates, extended to the free dofs with M g = 0 on the free
        rows (g_f = −M_ff⁻¹ M_fp rate; 0 for a diagonal mass). v − λ̇ g is the velocity
        relative to the boundary's motion that the damping acts on (see :meth:`step`)."""
        if self._g is None:
            self._g = self.op.accel(np.zeros(self.n), 1.0).copy()
        return self._g

    def mass_changed(self):
        """Call after the mass operator is refactorised (a restart's restore)."""
        self._g = None

    def step(self, dt: float):
        """Advance by dt (s).

        The damping force on the free rows is α (M v)_f, v the whole velocity, the
        prescribed dofs' included: α M_ff v_f for a diagonal mass, plus α M_fp v_p for the
        selective one (without that term the clamps' own motion stretched the selective
        mass's tows against the damping, and a fifth of the work went missing from the
        energy balance: ``tests/unit/test_explicit.py``). Written as α M v_r with
        v_r = v − λ̇ g (:meth:`harmonic_rates`; v_r = 0 at the prescribed dofs, and
        (M v_r)_f = (M v)_f since (M g)_f = 0), integrated by the trapezoidal rule. As
        gᵀ M v_r = 0 the dissipation rate is α v_rᵀ M v_r ≥ 0, and the reaction
        M a + α M v_r + f at the prescribed rows is the operator's M a₀ + f with a₀ the
        undamped acceleration."""
        h = 0.5 * dt
        al = self.alpha
        f0, v0 = self.f, self.v
        xa = self.x.array
        t1 = self.t + dt
        g, dg, ddlam = self._prescribed(t1)
        if al > 0.0:
            gh = self.harmonic_rates()
            dlam0, dlam1 = self.load(self.t)[1], self.load(t1)[1]
            vr0 = v0 - dlam0 * gh
            v_half = v0 - al * h * vr0 + h * self.a
        else:
            v_half = v0 + h * self.a
        du = dt * v_half
        du[self.pdofs] = g - xa[self.pdofs]
        xa += du
        xa[self.pdofs] = g  # exact values, no drift of the prescribed dofs
        k1 = 1 - self._k
        self.system.assemble_unconstrained_residual(self.x, self._F[k1])
        f1 = self._F[k1].array_r
        a1 = self.op.accel(f1, ddlam)
        if al > 0.0:
            v1 = (v_half + h * a1 + al * h * dlam1 * gh) / (1.0 + al * h)
        else:
            v1 = v_half + h * a1
        v1[self.pdofs] = dg
        r1 = self.op.reaction(a1, f1)
        loc = self._local
        loc[0] += 0.5 * (_dot(f0, du) + _dot(f1, du))
        loc[1] += 0.5 * _dot(self._r + r1, du[self.pdofs])
        if al > 0.0:
            vr = 0.5 * (vr0 + v1 - dlam1 * gh)
            vr[self.pdofs] = 0.0
            loc[2] += al * _dot(self.op.times(vr), du)
        self.v, self.a, self._r = v1, a1, r1
        self._k = k1
        self.t = t1
        self.steps += 1
        if self.steps % self.commit_every == 0:
            self.system.medium.commit()
        if self.steps >= self._next_refresh and hasattr(self.op, "refresh"):
            k_old = self._kinetic_local()
            lag = self.op.refresh()
            # the mass follows the tows' turning: ½ vᵀ M v jumps without work; booked
            loc[3] += self._kinetic_local() - k_old
            self._g = None
            self.a = self.op.accel(f1, ddlam)  # M changed: same force, new acceleration
            self._r = self.op.reaction(self.a, f1)
            grow = math.sqrt(LAG_TARGET / lag) if lag > 0.0 else 2.0
            self._interval = int(min(MAX_REFRESH_INTERVAL, max(1, self._interval * min(grow, 2.0))))
            self._next_refresh = self.steps + self._interval

    # -- reductions (collective) -------------------------------------------------------
    def _kinetic_local(self) -> float:
        """This rank's share of ½ vᵀ M v (lbf·in)."""
        return 0.5 * _dot(self.v, self.op.times(self.v))

    def energies(self) -> Energies:
        loc = np.array([self._kinetic_local(), *self._local])
        tot = np.zeros(5)
        self.comm.Allreduce(loc, tot, op=MPI.SUM)
        return Energies(
            kinetic=tot[0],
            internal=tot[1],
            external=tot[2],
            damping=tot[3],
            initial_kinetic=self._kinetic0,
            refresh=tot[4],
        )

    def staggered_kinetic_energy(self, dt: float) -> float:
        """½ v₋ᵀ M v₊ with v± = v ± dt/2 (a − α v), the half-step velocities around the
        current time for a step dt (collective). With it, K̃ + U(u) is exactly conserved by
        the scheme for a linear undamped system; the integer-time ½ vᵀMv differs from it
        by (dt²/8) aᵀMa, an O((ω dt)²) oscillation of the modes near the stable limit."""
        d = 0.5 * dt * np.where(self.free, self.a - self.alpha * self.v, 0.0)
        vm, vp = self.v - d, self.v + d
        return self.comm.allreduce(0.5 * _dot(vm, self.op.times(vp)))

    def finite(self) -> bool:
        """Are the state and the energies finite on every rank?"""
        ok = bool(
            np.isfinite(self._local).all()
            and np.isfinite(self.x.array_r).all()
            and np.isfinite(self.v).all()
            and np.isfinite(self.f).all()
        )
        return bool(self.comm.allreduce(ok, op=MPI.LAND))

    def destroy(self):
        self.op.destroy()
        for vec in (self.x, *self._F):
            vec.destroy()
