"""Strain measures of the membrane (2D-in-3D) and of the trusses (1D-in-3D), in UFL.

Membrane. On the quadrilateral mesh embedded in 3D, ``grad(u)`` is the tangential
gradient (3 × 3) and F = I + grad(u) maps reference tangent vectors to current ones. With
an orthonormal reference tangent frame A = [a₁ a₂] (3 × 2; a₁ along the load axis x
projected on the surface, a₂ = n × a₁), the in-plane right Cauchy–Green tensor in the
material axes is C = Aᵀ Fᵀ F A (2 × 2), and the strain is the **Hencky strain**
E = ½ ln C, in closed form for a 2 × 2 SPD matrix (no eigenvectors, no square root near
C = I):

    m = tr C / 2,  det = det C,  s = 1 − det / m²  (0 ≤ s < 1),
    ln C = (½ ln det − β m) I + β C,   β = g(s) / m,   g(s) = atanh(√s) / √s,

from ln C = ln λ₋ P₋ + ln λ₊ P₊ with λ± = m (1 ± √s); g is evaluated by its series
1 + s/3 + s²/5 + s³/7 + s⁴/9 for s < 10⁻³ and in closed form above.

Why Hencky (issue 3, measured in trials on the thesis mesh): Green–Lagrange hit a limit
point at ~19 % elongation (its transverse component saturates at −½ as the stretch goes
to 0, so the compacting central zone cannot build the stage-3 stiffness); log stretches
along the fibres with an arcsine shear angle made Newton erratic past ~19 % (the shear
measure folds back when an element flattens). In the Hencky strain the term ¼ ln det C
diverges as the area ratio J = √det C → 0: a barrier against element collapse, smooth
everywhere J > 0. Under the monotonic, coaxial stretches of the subroutine's use, the
accumulated small-strain increments sum to exactly this log strain.

Trusses. On the interval mesh, t₀ = J₀ (the reference cell's tangent, 3 × 1) and
t = t₀ + grad(u) t₀ the current one; the axial Green–Lagrange strain
ε = ½ (t·t / t₀·t₀ − 1) is exact for large rotations; tows carry strains of ~1e-7, so
the choice of the axial measure does not matter there.
"""

from __future__ import annotations

import ufl

__all__ = [
    "DET_FLOOR",
    "SERIES_LIMIT",
    "deformation_gradient",
    "hencky_strain",
    "membrane_frame",
    "right_cauchy_green",
    "truss_strain",
    "truss_tangent",
]

#: Floor of det C inside the Hencky strain (area ratio J = 1e-4).
DET_FLOOR = 1e-8

#: Below this s = 1 − det C / m² the series of atanh(√s)/√s is used (error < s⁵/11).
SERIES_LIMIT = 1e-3


def _vec(M, col: int):
    return ufl.as_vector([M[i, col] for i in range(3)])


def membrane_frame(mesh):
    """Orthonormal reference tangent frame A (3 × 2): a₁ ∥ x projected, a₂ = n × a₁."""
    J0 = ufl.Jacobian(mesh)
    n = ufl.cross(_vec(J0, 0), _vec(J0, 1))
    n = n / ufl.sqrt(ufl.dot(n, n))
    ex = ufl.as_vector([1.0, 0.0, 0.0])
    a1 = ex - ufl.dot(ex, n) * n
    a1 = a1 / ufl.sqrt(ufl.dot(a1, a1))
    a2 = ufl.cross(n, a1)
    return ufl.as_matrix([[a1[i], a2[i]] for i in range(3)])


def deformation_gradient(u):
    """F = I + grad u (3 × 3, tangential on a manifold mesh)."""
    return ufl.Identity(3) + ufl.grad(u)


def right_cauchy_green(u, A):
    """C = Aᵀ Fᵀ F A, the 2 × 2 right Cauchy–Green tensor in the material axes A."""
    FA = deformation_gradient(u) * A
    return FA.T * FA


def _g(s):
    """atanh(√s)/√s, smooth at s = 0."""
    series = 1.0 + s / 3.0 + s**2 / 5.0 + s**3 / 7.0 + s**4 / 9.0
    r = ufl.sqrt(ufl.max_value(s, SERIES_LIMIT))  # the closed form is used only above it
    closed = 0.5 * ufl.ln((1.0 + r) / (1.0 - r)) / r
    return ufl.conditional(ufl.lt(s, SERIES_LIMIT), series, closed)


def hencky_strain(C):
    """E = ½ ln C for a 2 × 2 SPD UFL tensor C (closed form, see the module docstring).

    det C is floored at ``DET_FLOOR`` (J = 1e-4) and s kept below 1, so that a Newton
    iterate that folds an element (J ≤ 0, where the log strain does not exist) still gets
    a finite residual and can recover; no admissible state is affected, since a
    converged step with J < ``solver.min_qp_jacobian`` (≥ 1e-4) is rejected anyway.
    """
    m = 0.5 * ufl.tr(C)
    det = ufl.max_value(ufl.det(C), DET_FLOOR)
    s = ufl.min_value(1.0 - det / m**2, 1.0 - 1e-12)
    beta = _g(s) / m
    ln_c = (0.5 * ufl.ln(det) - beta * m) * ufl.Identity(2) + beta * C
    return 0.5 * ln_c


def truss_tangent(mesh, u=None):
    """(t₀, t): reference and current tangent of the interval cells (3-vectors)."""
    J0 = ufl.Jacobian(mesh)
    t0 = _vec(J0, 0)
    if u is None:
        return t0, t0
    return t0, t0 + ufl.grad(u) * t0


def truss_strain(mesh, u):
    """Axial Green–Lagrange strain ε = ½ (|t|² / |t₀|² − 1) of the trusses."""
    t0, t = truss_tangent(mesh, u)
    return 0.5 * (ufl.dot(t, t) / ufl.dot(t0, t0) - 1.0)
