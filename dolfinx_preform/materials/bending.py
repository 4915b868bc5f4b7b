"""Bending stiffness of the blank: a discrete hinge energy on the membrane's interior edges.

The thesis ran the drape in LS-DYNA with *shell* elements for the transition medium
(thickness t = 0.016 in), so its blank had the shells' bending stiffness D = E t³ / 12 —
3.4e-6 lbf·in with stage 1's E = 10 psi, ν = 0 — as well as their membrane stiffness; a dry
fabric has a bending rigidity of its own. The membrane of :mod:`.transition_medium` has
none. ``medium.bending_stiffness`` D (lbf·in, per unit width) adds it as a hinge energy on
each interior edge e of the quad mesh:

    Π_b = Σ_e ∫_e ½ D |n⁺ − n⁻|² / h̄ ds,

with n± the unit normals of the two deformed quads at the edge's quadrature points (cross
product of the deformed covariant base vectors, oriented by the reference normal) and h̄
the mean of the two quads' sides (their diameter / √2: square cells). |n⁺ − n⁻|² =
4 sin²(θ/2) ≈ θ² for the hinge angle θ. On a square grid bent into a cylinder of radius R
along a grid line, each hinge across the bend turns by θ = h / R, so Π_b per unit area is
½ D / R², Kirchhoff's ½ D κ² (tested: ``tests/unit/test_bending.py``). The discrete
energy is not isotropic: bent at 45° to the grid it is ¼ D κ², and a sphere gives D κ²
against Kirchhoff's (1 + ν) D κ². It is a stiffness of the right size and kind for the
fabric's small resistance to bending, not an exact plate.

Interior-facet integrals need the facets between ranks on both sides, so a blank with
bending is partitioned with ``GhostMode.shared_facet`` (:func:`..mesh.load_preform`).
Residual and tangent come from UFL (``ufl.derivative``). Units: lbf·in (D, energy), in.
"""

from __future__ import annotations

import ufl

from ..checks import positive

import dolfinx.fem as fem  # isort: skip

__all__ = ["HingeBending"]


class HingeBending:
    """The hinge bending energy of stiffness ``D`` (lbf·in) on the membrane ``mesh``."""

    def __init__(self, mesh, D: float):
        positive("medium.bending_stiffness", D, "lbf·in")
        self.mesh = mesh
        self.D = fem.Constant(mesh, float(D))
        # two Gauss points per edge: one (the midpoint) halves the Jacobian's cost (158
        # against 298 ms on the thesis blank, loaded machine) but leaves the warping of the
        # bilinear quads unchecked, and the drape to 0.3 in then took 932 Newton
        # iterations against 466 with two points (D = 1e-5 lbf·in; benchmarks/drape.py)
        self.dS = ufl.Measure("dS", domain=mesh, metadata={"quadrature_degree": 2})

    def _normal(self, u):
        J = ufl.Jacobian(self.mesh)  # 3 × 2 reference covariant base vectors
        F = ufl.Identity(3) + ufl.grad(u)
        n = ufl.cross(F * J[:, 0], F * J[:, 1])
        N0 = ufl.cross(J[:, 0], J[:, 1])
        # orient every cell's normal alike: the reference blank lies in z = const
        sign = N0[2] / ufl.sqrt(ufl.dot(N0, N0))
        return sign * n / ufl.sqrt(ufl.dot(n, n))

    def energy(self, u):
        """The UFL bending energy Π_b of displacement u (lbf·in).

        Written as D (1 − n⁺·n⁻) / h̄, which is ½ D |n⁺ − n⁻|² / h̄ exactly for unit
        normals: UFL then does not differentiate the identities n±·n± = 1, and the
        Jacobian's kernel is cheaper. Measured on the thesis blank (shell Jacobian,
        membrane and bending, loaded machine): 43–47 against 65 ms, the same matrix and
        residual norms to 12 digits."""
        n = self._normal(u)
        h = ufl.CellDiameter(self.mesh) / ufl.sqrt(2.0)
        return self.D * (1.0 - ufl.dot(n("+"), n("-"))) / (0.5 * (h("+") + h("-"))) * self.dS

    def residual(self, u, v):
        """δΠ_b: the form the coupled system adds to the membrane residual (lbf)."""
        return ufl.derivative(self.energy(u), u, v)
