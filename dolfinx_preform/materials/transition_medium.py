"""The thesis' transition-medium law in DOLFINx, with its history at quadrature points.

The LS-DYNA subroutine (BRIEF §3; the reference transcription is
:mod:`.reference`) is hypoelastic: in the element's local frame it adds
``C_stage : Δε`` to the stress, the stage (1, 2, 3 → E = 10, 20, 190 psi) being picked
from the accumulated transverse strain, with G = 60 psi constant in shear. Here, at every
quadrature point of the membrane:

* the strain is the Hencky strain E = ½ ln C in the material axes (see
  :mod:`..kinematics` for why), Voigt ``[E₁₁, E₂₂, 2E₁₂]``;
* the converged state of the last step holds the strain Eₙ, the stress σₙ and the stage
  kₙ (quadrature functions);
* during Newton the *trial* stress is σ = σₙ + C(k) : (E(u) − Eₙ) with the increment's
  stage k fixed, so the residual stays smooth inside a solve; k starts as the last
  converged stage kₙ and, after a converged solve, :meth:`update_step_stage` takes it
  from the new transverse strain, as the subroutine does (it picks the stage from the
  updated ``hisv(2)``), and the load loop solves again until no point changes stage
  (without that "stage lag" the force past jamming carried a first-order step-size
  error: 5 % at 20 % elongation with the default steps, measured by the explicit
  solver's comparison);
* after a converged step, :meth:`TransitionMedium.commit` stores E, σ and the stage of
  the new transverse strain E₂₂ (the subroutine's ``hisv(2)``, which for these
  monotonic, coaxial paths equals the log strain; the real history is in σ).

The internal virtual work is ∫ t₀ σ : δE dA₀ (t₀ = 0.016 in, reference area), and the
tangent is its exact UFL derivative with σₙ, Eₙ, kₙ frozen: consistent, so Newton
converges quadratically within a stage. Units: psi, in.
"""

from __future__ import annotations

from dataclasses import dataclass

import basix.ufl
import numpy as np
import ufl

from .. import compat
from ..kinematics import hencky_strain, membrane_frame, right_cauchy_green
from .reference import TransitionMediumParameters, stage_of

import dolfinx.fem as fem  # isort: skip

__all__ = ["QUADRATURE_DEGREE", "STAGE_RULES", "MediumState", "TransitionMedium"]

#: How a step's stress increment picks its stage (see :meth:`TransitionMedium.stress_voigt`).
STAGE_RULES = ("path", "step")

#: 2 × 2 Gauss points on the quadrilaterals (full integration).
QUADRATURE_DEGREE = 2


@dataclass(frozen=True, slots=True)
class MediumState:
    """The converged history of a :class:`TransitionMedium` on one rank (owned and ghost
    quadrature points): Hencky strain and stress (psi) in Voigt form, stage."""

    strain: np.ndarray
    stress: np.ndarray
    stage: np.ndarray


class TransitionMedium:
    """Transition-medium law on a membrane mesh.

    Attributes:
        params: the law's parameters.
        dx: the membrane measure with the law's quadrature.
        strain_n, stress_n: converged Hencky strain [E₁₁, E₂₂, 2E₁₂] and stress
            [σ₁₁, σ₂₂, σ₁₂] (psi) at the quadrature points.
        stage_n: converged stage (1, 2, 3) at the quadrature points.
    """

    def __init__(
        self, mesh, params: TransitionMediumParameters | None = None, stage_rule: str = "path"
    ):
        if stage_rule not in STAGE_RULES:
            raise ValueError(f"stage_rule must be one of {STAGE_RULES}, not {stage_rule!r}")
        self.mesh = mesh
        self.params = params or TransitionMediumParameters()
        self.stage_rule = stage_rule
        p = self.params
        moduli = ((p.E1, p.nu1), (p.E2, p.nu2), (p.E3, p.nu3))
        # plane-stress Hooke per stage: E/(1−ν²) [[1, ν], [ν, 1]]
        self._stage_c11 = tuple(E / (1.0 - nu**2) for E, nu in moduli)
        self._stage_c12 = tuple(E * nu / (1.0 - nu**2) for E, nu in moduli)
        cell = mesh.basix_cell()
        qv = basix.ufl.quadrature_element(cell, value_shape=(3,), degree=QUADRATURE_DEGREE)
        qs = basix.ufl.quadrature_element(cell, value_shape=(), degree=QUADRATURE_DEGREE)
        self.Q3 = fem.functionspace(mesh, qv)
        self.Q = fem.functionspace(mesh, qs)
        self.strain_n = fem.Function(self.Q3, name="strain")
        self.stress_n = fem.Function(self.Q3, name="stress")
        self.stage_n = fem.Function(self.Q, name="stage")
        self.stage_n.x.array[:] = 1.0
        # stage moduli at the points (refreshed on commit)
        self._c11 = fem.Function(self.Q)
        self._c12 = fem.Function(self.Q)
        self._refresh_moduli()
        self.dx = ufl.Measure(
            "dx",
            domain=mesh,
            metadata={"quadrature_degree": QUADRATURE_DEGREE, "quadrature_rule": "default"},
        )
        self.frame = membrane_frame(mesh)
        self._points = compat.interpolation_points(self.Q)
        if callable(self._points):  # property vs method across versions
            self._points = self._points()

    # -- UFL -----------------------------------------------------------------------------
    def strain(self, u):
        """Hencky strain tensor (2 × 2) of the displacement u in the material axes."""
        return hencky_strain(right_cauchy_green(u, self.frame))

    def strain_voigt(self, u):
        E = self.strain(u)
        return ufl.as_vector([E[0, 0], E[1, 1], 2.0 * E[0, 1]])

    def stress_voigt(self, u):
        """Trial stress [σ₁₁, σ₂₂, σ₁₂] (psi) of the step from the converged state to u.

        ``stage_rule = "path"``: σₙ + Σₖ fₖ Cₖ : ΔE, the rate form dσ = C(stage(e₂₂)) dE
        integrated exactly along the straight strain path Eₙ → E(u), fₖ being the share
        of that path whose transverse strain lies in stage k. ``"step"``: σₙ + C(k) : ΔE
        with the increment's stage k held fixed (see :meth:`update_step_stage`).
        """
        d = self.strain_voigt(u) - self.strain_n
        p = self.params
        s_n = self.stress_n
        if self.stage_rule == "path":
            shares = self._path_shares(self.strain_n[1], self.strain_voigt(u)[1])
            c11 = sum(f * c for f, c in zip(shares, self._stage_c11, strict=True))
            c12 = sum(f * c for f, c in zip(shares, self._stage_c12, strict=True))
        else:
            c11, c12 = self._c11, self._c12
        return ufl.as_vector(
            [
                s_n[0] + c11 * d[0] + c12 * d[1],
                s_n[1] + c12 * d[0] + c11 * d[1],
                s_n[2] + p.capa * p.G * d[2],
            ]
        )

    def _path_shares(self, e_n, e):
        """Shares (f₁, f₂, f₃) of the straight path e_n → e (transverse strain) that lie in
        each stage: stage 1 above eps_stage2, stage 3 below eps_stage3 (the subroutine's
        comparisons, :func:`.reference.stage_of`). Continuous in e; for a vanishing
        increment, the stage of e."""
        a, b = self.params.eps_stage2, self.params.eps_stage3
        lo, hi = ufl.min_value(e_n, e), ufl.max_value(e_n, e)
        span = hi - lo
        tiny = 1e-14
        safe = ufl.max_value(span, tiny)
        len1 = ufl.max_value(hi - ufl.max_value(lo, a), 0.0)
        len3 = ufl.max_value(ufl.min_value(hi, b) - lo, 0.0)
        f1 = ufl.conditional(
            ufl.gt(span, tiny), len1 / safe, ufl.conditional(ufl.gt(e, a), 1.0, 0.0)
        )
        f3 = ufl.conditional(
            ufl.gt(span, tiny), len3 / safe, ufl.conditional(ufl.lt(e, b), 1.0, 0.0)
        )
        return f1, 1.0 - f1 - f3, f3

    def residual(self, u, v):
        """∫ t₀ σ : δE dA₀ (lbf·in per unit virtual displacement)."""
        s = self.stress_voigt(u)
        S = ufl.as_matrix([[s[0], s[2]], [s[2], s[1]]])
        dE = ufl.derivative(self.strain(u), u, v)
        return self.params.thickness * ufl.inner(S, dE) * self.dx

    def area_ratio(self, u):
        """J = √det C, the current over reference area at the quadrature points."""
        return ufl.sqrt(ufl.det(right_cauchy_green(u, self.frame)))

    # -- state ---------------------------------------------------------------------------
    def _refresh_moduli(self):
        self._set_moduli(self.stage_n.x.array)
        self._step_stage = np.rint(self.stage_n.x.array).astype(int)

    def _set_moduli(self, stage):
        stage = np.rint(stage).astype(int)
        E = np.choose(stage - 1, [self.params.E1, self.params.E2, self.params.E3])
        nu = np.choose(stage - 1, [self.params.nu1, self.params.nu2, self.params.nu3])
        # plane-stress Hooke: E/(1−ν²) [[1, ν], [ν, 1]] (reference.plane_stress_stiffness)
        self._c11.x.array[:] = E / (1.0 - nu**2)
        self._c12.x.array[:] = E * nu / (1.0 - nu**2)

    def expression(self, ufl_expr):
        return fem.Expression(ufl_expr, self._points)

    def make_commit(self, u):
        """Compile the commit expressions for displacement function ``u`` (once)."""
        self._e_strain = self.expression(self.strain_voigt(u))
        self._e_stress = self.expression(self.stress_voigt(u))
        self._e_area = self.expression(self.area_ratio(u))
        self._tmp3 = fem.Function(self.Q3)
        self._tmpJ = fem.Function(self.Q)

    def commit(self):
        """Store the converged strain, stress and stage (call after a converged step)."""
        self._tmp3.interpolate(self._e_stress)  # uses the old strain_n: evaluate first
        self.stress_n.x.array[:] = self._tmp3.x.array
        self.strain_n.interpolate(self._e_strain)
        e_yy = self.strain_n.x.array.reshape(-1, 3)[:, 1]
        self.stage_n.x.array[:] = stage_of(e_yy, self.params)
        self._refresh_moduli()

    def snapshot(self) -> MediumState:
        """A copy of the converged history (strain, stress, stage) on this rank."""
        return MediumState(
            strain=self.strain_n.x.array.copy(),
            stress=self.stress_n.x.array.copy(),
            stage=self.stage_n.x.array.copy(),
        )

    def restore(self, state: MediumState):
        """Back to a :meth:`snapshot`: the converged history and the stage moduli that
        follow it (the increment's stage is reset to the converged one)."""
        for f, a in zip(
            (self.strain_n, self.stress_n, self.stage_n),
            (state.strain, state.stress, state.stage),
            strict=True,
        ):
            if a.shape != f.x.array.shape:
                raise ValueError(
                    f"medium state of {a.shape} values does not fit this medium's {f.x.array.shape}"
                )
            f.x.array[:] = a
        self._refresh_moduli()

    def reset_step_stage(self):
        """The increment's stage back to the converged one (start of every attempt)."""
        self._refresh_moduli()

    def update_step_stage(self) -> int:
        """Take the increment's stage from the current (trial) transverse strain.

        As the subroutine does, which picks the stage from the *updated* ``hisv(2)``;
        the load loop re-solves the step until no point changes stage. Returns how many
        of this rank's points changed.
        """
        if self.stage_rule == "path":
            return 0  # the path rule takes every stage the step passes through already
        self._tmp3.interpolate(self._e_strain)
        new = stage_of(self._tmp3.x.array.reshape(-1, 3)[:, 1], self.params)
        changed = int(np.count_nonzero(new != self._step_stage))
        if changed:
            self._step_stage = np.asarray(new, dtype=int)
            self._set_moduli(self._step_stage)
        return changed

    def min_area_ratio(self) -> float:
        """Smallest J at this rank's quadrature points for the current u (local)."""
        self._tmpJ.interpolate(self._e_area)
        a = self._tmpJ.x.array
        return float(a.min()) if a.size else np.inf
