"""The Mooney–Rivlin shell law of the thesis' rack-edge pinned model (§2.4.1, p. 25–26).

The thesis: "The Mooney-Rivlin material model was used for the shell elements ... this
material stiffens up with increasing strain" (its Fig. 12), "the material constants were
chosen to get the fiber angle to jam at half fiber angle of 18°" (§3.4.1), run in MARC.
It gives neither the form of the law nor the constants. Our reading, with every
assumption marked:

* *assumption*: MARC's generalised (five-term) Mooney–Rivlin strain energy per unit
  reference volume, of which the thesis' "stiffens up with increasing strain" needs a
  higher-order term (the two-term law does not stiffen in shear):

      W = C10 (I1 − 3) + C01 (I2 − 3) + C11 (I1 − 3)(I2 − 3) + C20 (I1 − 3)² + C30 (I1 − 3)³;

* incompressible, plane stress (a membrane): with the in-plane right Cauchy–Green
  tensor C (2 × 2, :func:`..kinematics.right_cauchy_green`) the thickness stretch is
  λ3 = 1/√det C, so I1 = tr C + 1/det C, I2 = det C + tr C / det C, and the current
  thickness is t = t0 / J (J = √det C, the area ratio); the pressure drops out through
  σ33 = 0. The internal energy is ∫ t0 W dA0 (t0 = 0.016 in), the residual its exact
  first variation and the tangent its second (UFL derivatives): hyperelastic, no
  history;
* *assumption*: the constants. C10 + C01 = E/6 with E = 10 psi, the transition medium's
  stage-1 modulus (an incompressible solid's small-strain Young's modulus is
  6 (C10 + C01)), split C01 = C10/4; C30 is the stiffening term tuned so that the
  pinned ±50° 8 × 4 in preform jams at an 18° centre half angle (the study,
  :mod:`..cases.unit_cell_study`, measures where it does). :data:`THESIS_TUNED` holds
  the values used; C11 = C20 = 0.

Units: psi (the constants, stresses), in.
"""

from __future__ import annotations

from dataclasses import dataclass

import basix.ufl
import numpy as np
import ufl

from .. import compat
from ..checks import finite, positive
from ..exceptions import InputError
from ..kinematics import membrane_frame, right_cauchy_green

import dolfinx.fem as fem  # isort: skip

__all__ = [
    "THESIS_TUNED",
    "MooneyRivlin",
    "MooneyRivlinParameters",
    "invariants",
    "plane_stress_cauchy",
    "strain_energy",
]

QUADRATURE_DEGREE = 2


@dataclass(frozen=True, slots=True)
class MooneyRivlinParameters:
    """Constants of the generalised Mooney–Rivlin law (psi) and the shell thickness (in).

    The law must be stable at small strain: C10 + C01 > 0 (the initial shear modulus is
    2 (C10 + C01)); the higher-order constants must be >= 0 so that the stiffening is
    monotonic.
    """

    C10: float = 10.0 / 6.0 * 0.8  # psi
    C01: float = 10.0 / 6.0 * 0.2  # psi
    C11: float = 0.0  # psi
    C20: float = 0.0  # psi
    C30: float = 0.0  # psi
    thickness: float = 0.016  # in

    def __post_init__(self):
        for name in ("C10", "C01", "C11", "C20", "C30"):
            object.__setattr__(self, name, finite(f"mooney_rivlin.{name}", getattr(self, name)))
        positive("mooney_rivlin.thickness", self.thickness, "in")
        if self.C10 + self.C01 <= 0.0:
            raise InputError(
                "mooney_rivlin.C10",
                f"C10 + C01 = {self.C10 + self.C01:g} psi must be > 0 (initial shear modulus)",
            )
        for name in ("C11", "C20", "C30"):
            if getattr(self, name) < 0.0:
                raise InputError(
                    f"mooney_rivlin.{name}", f"{getattr(self, name):g} psi must be >= 0"
                )

    @property
    def shear_modulus(self) -> float:
        """Initial shear modulus 2 (C10 + C01) (psi)."""
        return 2.0 * (self.C10 + self.C01)


#: The constants used by the unit-cell study: C10 + C01 = 10/6 psi (stage-1 modulus 10
#: psi) and C30 chosen so that the pinned ±50° preform jams at an ~18° centre half angle.
#: Scan (``benchmarks/unit_cells.py --scan``, 31 × 13 rhombi; knee angle of the force
#: curve, ``benchmarks/results/unit_cells.json``): C30 = 2, 5, 10, 20, 50, 100, 200 psi
#: -> 11.99, 13.24, 14.26, 15.32, 16.78, 17.98, 19.22°; hence 100 psi.
THESIS_TUNED = MooneyRivlinParameters(C30=100.0)


def invariants(c11, c22, c12):
    """I1, I2 of the incompressible plane-stress state with in-plane C = [[c11, c12],
    [c12, c22]] (λ3² = 1/det C); numbers, numpy arrays or UFL expressions."""
    det = c11 * c22 - c12 * c12
    tr = c11 + c22
    return tr + 1.0 / det, det + tr / det


def strain_energy(p: MooneyRivlinParameters, I1, I2):
    """W(I1, I2) per unit reference volume (psi)."""
    a, b = I1 - 3.0, I2 - 3.0
    return p.C10 * a + p.C01 * b + p.C11 * a * b + p.C20 * a**2 + p.C30 * a**3


def plane_stress_cauchy(p: MooneyRivlinParameters, l1: float, l2: float) -> tuple[float, float]:
    """Closed-form Cauchy stresses (σ11, σ22) (psi) of the incompressible membrane under
    the homogeneous in-plane stretches λ1, λ2 (principal, along x and y), σ33 = 0:

        σii = 2 (λi² − λ3²) (W1 + λj² W2),  λ3 = 1/(λ1 λ2),  j ≠ i,

    with W1 = ∂W/∂I1, W2 = ∂W/∂I2 (the textbook result for incompressible
    Mooney–Rivlin sheets; independent of the UFL route, which differentiates W(C))."""
    l3 = 1.0 / (l1 * l2)
    I1 = l1**2 + l2**2 + l3**2
    I2 = (l1 * l2) ** 2 + (l2 * l3) ** 2 + (l3 * l1) ** 2
    a, b = I1 - 3.0, I2 - 3.0
    W1 = p.C10 + p.C11 * b + 2.0 * p.C20 * a + 3.0 * p.C30 * a**2
    W2 = p.C01 + p.C11 * a
    s11 = 2.0 * (l1**2 - l3**2) * (W1 + l2**2 * W2)
    s22 = 2.0 * (l2**2 - l3**2) * (W1 + l1**2 * W2)
    return s11, s22


class MooneyRivlin:
    """The incompressible plane-stress Mooney–Rivlin membrane on a membrane mesh.

    Drop-in for :class:`~.transition_medium.TransitionMedium` in
    :class:`~..solver.system.CoupledSystem` (``medium_factory=lambda mesh:
    MooneyRivlin(mesh, params)``): it has the same hooks, which are trivial for a law
    without history (one "stage", nothing to commit).
    """

    def __init__(self, mesh, params: MooneyRivlinParameters | None = None):
        self.mesh = mesh
        self.params = params or THESIS_TUNED
        cell = mesh.basix_cell()
        qs = basix.ufl.quadrature_element(cell, value_shape=(), degree=QUADRATURE_DEGREE)
        self.Q = fem.functionspace(mesh, qs)
        self.stage_n = fem.Function(self.Q, name="stage")  # one stage: always 1
        self.stage_n.x.array[:] = 1.0
        self.dx = ufl.Measure(
            "dx",
            domain=mesh,
            metadata={"quadrature_degree": QUADRATURE_DEGREE, "quadrature_rule": "default"},
        )
        self.frame = membrane_frame(mesh)
        self._points = compat.interpolation_points(self.Q)
        if callable(self._points):
            self._points = self._points()

    # -- UFL -----------------------------------------------------------------------------
    def invariants(self, u):
        C = right_cauchy_green(u, self.frame)
        return invariants(C[0, 0], C[1, 1], C[0, 1])

    def energy(self, u):
        """∫ t0 W dA0 (lbf·in)."""
        I1, I2 = self.invariants(u)
        return self.params.thickness * strain_energy(self.params, I1, I2) * self.dx

    def residual(self, u, v):
        """First variation of the energy (lbf·in per unit virtual displacement)."""
        return ufl.derivative(self.energy(u), u, v)

    def area_ratio(self, u):
        return ufl.sqrt(ufl.det(right_cauchy_green(u, self.frame)))

    # -- the history hooks of the load loop (none for a hyperelastic law) ------------------
    def make_commit(self, u):
        self._e_area = fem.Expression(self.area_ratio(u), self._points)
        self._tmpJ = fem.Function(self.Q)

    def commit(self):
        """Nothing to store: the law has no history."""

    def reset_step_stage(self):
        """No stages."""

    def update_step_stage(self) -> int:
        """No stages: no point ever changes one."""
        return 0

    def min_area_ratio(self) -> float:
        """Smallest J at this rank's quadrature points for the current u (local)."""
        self._tmpJ.interpolate(self._e_area)
        a = self._tmpJ.x.array
        return float(a.min()) if a.size else np.inf
