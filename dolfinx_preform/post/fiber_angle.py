"""Fiber angle at the tow crossings, as a DG0 field on the membrane.

In the checkerboard every crossing shell carries both tows as its diagonals, so the
current angle between the two crossing tow segments is the angle between the current
diagonals of the quad, x₁₁ − x₀₀ and x₁₀ − x₀₁ in reference coordinates. For the bilinear
map x(ξ, η) both are exact in terms of the current tangents at the cell centre,
t_ξ = ∂x/∂ξ, t_η = ∂x/∂η (ξ = η = ½):

    d₊ = t_ξ + t_η,    d₋ = t_ξ − t_η,    t = (I + ∇u) J₀,

with J₀ the reference Jacobian (3 × 2 on the 2D-in-3D mesh; ∇u J₀ = ∂u/∂ξ because
J₀⁺ J₀ = I). Each diagonal is oriented so that it points along +x in the undeformed
preform (``sign(d·e_x)`` at u = 0), which makes the value the *full* fiber angle between
the tows measured across the load axis: 90° in an undeformed ±45° fabric, decreasing as
a bias-extension specimen scissors. The half fiber angle (tow to load axis) is half of
it. Degrees. Cells that carry no tow get NaN (no crossing there).

:func:`fiber_angle_field` computes it in numpy from the corner positions
(:func:`fiber_angle_values`, 0.3 ms on the thesis blank, median of 50);
:func:`fiber_angle_expression` is the same angle in UFL, for forms and for the test that
the two agree (compiling it took 3 ms at every call, which the drape paid at every step).
"""

from __future__ import annotations

import numpy as np
import ufl

from .. import tags
from .measures import cell_node_positions

import dolfinx.fem as fem  # isort: skip

__all__ = ["fiber_angle_expression", "fiber_angle_field", "fiber_angle_values"]


def fiber_angle_expression(mesh, u=None):
    """UFL expression of the full angle (degrees) between the two quad diagonals."""
    J0 = ufl.Jacobian(mesh)
    Jc = J0 if u is None else J0 + ufl.grad(u) * J0
    e0, e1 = (
        ufl.as_vector([J0[i, 0] for i in range(3)]),
        ufl.as_vector([J0[i, 1] for i in range(3)]),
    )
    t0, t1 = (
        ufl.as_vector([Jc[i, 0] for i in range(3)]),
        ufl.as_vector([Jc[i, 1] for i in range(3)]),
    )
    s_plus = ufl.sign((e0 + e1)[0])
    s_minus = ufl.sign((e0 - e1)[0])
    d_plus, d_minus = s_plus * (t0 + t1), s_minus * (t0 - t1)
    c = ufl.dot(d_plus, d_minus) / ufl.sqrt(ufl.dot(d_plus, d_plus) * ufl.dot(d_minus, d_minus))
    # Clamp round-off outside [-1, 1] before acos.
    c = ufl.max_value(ufl.min_value(c, 1.0), -1.0)
    return ufl.acos(c) * 180.0 / np.pi


def fiber_angle_values(mesh, u=None) -> np.ndarray:
    """The full angle (degrees) between the two quad diagonals of every local cell
    (owned and ghost), in numpy: the same angle as :func:`fiber_angle_expression`, whose
    diagonals at the centre are d₊ = x₃ − x₀ and d₋ = x₁ − x₂ (DOLFINx's corners v0 =
    (0,0), v1 = (1,0), v2 = (0,1), v3 = (1,1)), without compiling an expression. A
    degenerate cell (a diagonal of zero length) or a non-finite u gives NaN here, where
    the compiled expression's clamp (fmin/fmax) would give 0°."""
    X, x = cell_node_positions(mesh, u)
    d_plus = np.sign(X[:, 3, 0] - X[:, 0, 0])[:, None] * (x[:, 3] - x[:, 0])
    d_minus = np.sign(X[:, 1, 0] - X[:, 2, 0])[:, None] * (x[:, 1] - x[:, 2])
    pp = np.einsum("ci,ci->c", d_plus, d_plus)
    mm = np.einsum("ci,ci->c", d_minus, d_minus)
    c = np.einsum("ci,ci->c", d_plus, d_minus) / np.sqrt(pp * mm)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def fiber_angle_field(preform, u=None, out: fem.Function | None = None) -> fem.Function:
    """DG0 field of the full fiber angle (deg) at each crossing; NaN on plain shells.

    Args:
        preform: a :class:`~dolfinx_preform.mesh.PreformMesh`.
        u: membrane displacement (P1 vector, in; its ghosts up to date); ``None`` for
            the undeformed preform.
        out: a DG0 function to fill (re-used across load steps), else a new one.
    """
    mesh = preform.membrane
    if out is None:
        out = fem.Function(fem.functionspace(mesh, ("DG", 0)), name="fiber_angle")
    dofs = out.function_space.dofmap.list[:, 0]
    out.x.array[dofs] = fiber_angle_values(mesh, u)
    plain = preform.membrane_cells.find(tags.PLAIN_SHELL)
    out.x.array[dofs[plain]] = np.nan
    out.x.scatter_forward()
    return out
