"""Tows: large-rotation, small-strain trusses, with a mixed-integration-point tangent.

Each tow segment is a 2-node truss with axial force N = EA ε, ε the axial Green–Lagrange
strain (:func:`..kinematics.truss_strain`), E = 10.0e6 psi (S-2 glass fibre modulus,
thesis Table 1) and A the tow section (``TowSection``: the thesis gives thickness
0.016 in and width 0.21 in; an elliptical section, A = π/4 · w · t = 2.64e-3 in², is
assumed by default, a rectangle w · t as the alternative).

Residual: ∫ N(u) δε dL₀. Exact tangent: ∫ EA δε Δε + N(u) Δδε dL₀. The tows are about
10⁵ times stiffer than the membrane and carry strains of ~1e-7, so N(u_k) at an
intermediate Newton iterate is dominated by the iterate's error (the ½|Δu'|² term of ε
times a huge EA), and the geometric term N(u_k) Δδε throws Newton off (trials: 25–50
iterations a step). The **mixed-integration-point** (MIP) tangent of Magisano & Garcea
uses instead the force *extrapolated* from the previous iterate,

    N* = N(u_{k−1}) + EA ε'(u_{k−1})[u_k − u_{k−1}],

the force a mixed (stress-as-unknown) formulation would carry; only the tangent changes,
not the residual, so the converged solution is the same. On the first iteration of a
step N* = N(u_k). Units: psi, in², lbf.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import ufl

from .. import compat
from ..checks import positive
from ..exceptions import InputError
from ..kinematics import truss_strain, truss_tangent

import dolfinx.fem as fem  # isort: skip

__all__ = ["TowLaw", "TowSection"]


@dataclass(frozen=True, slots=True)
class TowSection:
    """Tow material and section. E (psi), width and thickness (in), shape."""

    E: float = 10.0e6  # psi
    width: float = 0.21  # in
    thickness: float = 0.016  # in
    shape: str = "ellipse"

    def __post_init__(self):
        positive("tows.E", self.E, "psi")
        positive("tows.width", self.width, "in")
        positive("tows.thickness", self.thickness, "in")
        if self.shape not in ("ellipse", "rectangle"):
            raise InputError("tows.section", f"{self.shape!r}: must be 'ellipse' or 'rectangle'")

    @property
    def area(self) -> float:
        """Section area (in²)."""
        f = math.pi / 4.0 if self.shape == "ellipse" else 1.0
        return f * self.width * self.thickness

    @property
    def EA(self) -> float:
        """Axial stiffness (lbf)."""
        return self.E * self.area


class TowLaw:
    """Truss forms on the tow mesh for displacement ``u`` (P1 vector on the tow mesh)."""

    def __init__(
        self,
        mesh,
        u: fem.Function,
        section: TowSection | None = None,
        mip=True,
        compression_ratio: float = 1.0,
        slack_strain: float = 1e-5,
    ):
        self.mesh = mesh
        if not 0.0 <= compression_ratio <= 1.0:
            raise InputError("tows.compression_ratio", f"{compression_ratio:g}: must be in [0, 1]")
        self.compression_ratio = float(compression_ratio)
        if not 0.0 < slack_strain < 1e-2:
            raise InputError("tows.slack_strain", f"{slack_strain:g}: must be in (0, 0.01)")
        self.slack_strain = float(slack_strain)
        self.u = u
        self.section = section or TowSection()
        self.mip = mip
        V = u.function_space
        self.v = ufl.TestFunction(V)
        self.du = ufl.TrialFunction(V)
        self.dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 2})
        EA = fem.Constant(mesh, float(self.section.EA))
        self.EA = EA
        eps = truss_strain(mesh, u)
        self.eps = eps
        deps_v = ufl.derivative(eps, u, self.v)
        deps_du = ufl.derivative(eps, u, self.du)
        ddeps = ufl.derivative(deps_v, u, self.du)
        N, stiff = self._law(eps)
        self.residual_form = N * deps_v * self.dx
        D0 = fem.functionspace(mesh, ("DG", 0))
        self.N_star = fem.Function(D0, name="tow_force_mip")
        N_geo = self.N_star if mip else N
        self.jacobian_form = (stiff * deps_du * deps_v + N_geo * ddeps) * self.dx
        # N* = EA (ε(u_prev) + ε'(u_prev)[u − u_prev]); P1 trusses: constant per cell
        self.u_prev = fem.Function(V)
        eps_prev = truss_strain(mesh, self.u_prev)
        t0, t_prev = truss_tangent(mesh, self.u_prev)
        lin = ufl.dot(t_prev, ufl.grad(u - self.u_prev) * t0) / ufl.dot(t0, t0)
        pts = compat.interpolation_points(D0)
        pts = pts() if callable(pts) else pts
        N_prev, stiff_prev = self._law(eps_prev)
        self._N_star_expr = fem.Expression(N_prev + stiff_prev * lin, pts)
        self._N_expr = fem.Expression(N, pts)
        self._first = True

    def _law(self, eps):
        """Axial force N(ε) and tangent stiffness dN/dε (lbf) as UFL expressions.

        Full tows: N = EA ε. With a compression ratio r < 1 (dry tows buckle; Skordos et
        al. 2007 switch compressed tows off), N = r EA ε + (1 − r) EA q(ε) with the C¹
        ramp q = 0 (ε ≤ 0), ε²/(2δ) (0 < ε < δ), ε − δ/2 (ε ≥ δ), δ = ``slack_strain``:
        the tangent rises from r EA to EA over δ instead of jumping, which a Newton
        iterate crossing ε = 0 needs (a jump makes it cycle between slack and taut).
        A taut tow is thereby δ/2 longer in effect (a strain bias of δ/2, 5e-6 at the
        default δ = 1e-5).
        """
        EA = self.EA
        r = self.compression_ratio
        if r >= 1.0:
            return EA * eps, EA
        d = self.slack_strain
        q = ufl.conditional(
            ufl.le(eps, 0.0), 0.0, ufl.conditional(ufl.lt(eps, d), eps**2 / (2 * d), eps - d / 2)
        )
        dq = ufl.conditional(ufl.le(eps, 0.0), 0.0, ufl.conditional(ufl.lt(eps, d), eps / d, 1.0))
        return EA * (r * eps + (1 - r) * q), EA * (r + (1 - r) * dq)

    def start_step(self):
        """Next tangent uses N* = N(u): call at the start of each load step."""
        self._first = True

    def update_tangent_force(self):
        """Set N* from the previous iterate (call before each Jacobian assembly)."""
        if not self.mip:
            return
        if self._first:
            self.N_star.interpolate(self._N_expr)
            self._first = False
        else:
            self.N_star.interpolate(self._N_star_expr)
        self.u_prev.x.array[:] = self.u.x.array

    def axial_force(self, out: fem.Function | None = None) -> fem.Function:
        """DG0 axial force N = EA ε (lbf) of the current u."""
        if out is None:
            out = fem.Function(self.N_star.function_space, name="tow_force")
        out.interpolate(self._N_expr)
        return out
