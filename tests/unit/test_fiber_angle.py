"""Fiber angle at the crossings as a DG0 field (serial and MPI)."""

import math

import dolfinx.fem as fem
import numpy as np
import pytest

from dolfinx_preform import tags
from dolfinx_preform.mesh import load_preform
from dolfinx_preform.post.fiber_angle import fiber_angle_field


def _crossing_values(pm, f):
    cells = pm.membrane_cells.find(tags.CROSSING_SHELL)
    return f.x.array[f.function_space.dofmap.list[cells].ravel()]


def _exact(A, d1, d2):
    a, b = A @ d1, A @ d2
    return math.degrees(math.acos(a @ b / np.linalg.norm(a) / np.linalg.norm(b)))


@pytest.mark.parametrize("theta0", [45.0, 30.0])
def test_undeformed_is_twice_the_initial_half_angle(msh_file, comm, theta0):
    hx = 0.25
    hy = hx * math.tan(math.radians(theta0))
    pm = load_preform(msh_file(2.0, 4 * hy, hx, theta0), comm)
    f = fiber_angle_field(pm)
    np.testing.assert_allclose(_crossing_values(pm, f), 2 * theta0, atol=1e-9)
    plain = pm.membrane_cells.find(tags.PLAIN_SHELL)
    assert np.all(np.isnan(f.x.array[f.function_space.dofmap.list[plain].ravel()]))


@pytest.mark.parametrize(
    "A",
    [
        np.array([[1.3, 0.2, 0.0], [-0.1, 0.7, 0.0], [0.3, 0.4, 0.0]]),  # stretch + lift
        np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) * 2.5,  # dilation
        # rotation about y by 60° then shear: out of plane
        np.array([[0.5, 0.3, 0.0], [0.0, 1.0, 0.0], [-math.sqrt(3) / 2, 0.0, 0.0]]),
    ],
)
def test_affine_map_gives_exact_angle(msh_file, comm, A):
    pm = load_preform(msh_file(2.0, 1.0, 0.25), comm)
    V = fem.functionspace(pm.membrane, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    u.interpolate(lambda x: (A - np.eye(3)) @ x)
    f = fiber_angle_field(pm, u)
    exact = _exact(A, np.array([1.0, 1.0, 0.0]), np.array([1.0, -1.0, 0.0]))
    np.testing.assert_allclose(_crossing_values(pm, f), exact, atol=1e-9)


def test_pin_jointed_scissoring(msh_file, comm):
    """Pure trellising of the tows to half angle θ: the field reads 2θ everywhere."""
    pm = load_preform(msh_file(2.0, 1.0, 0.25), comm)
    V = fem.functionspace(pm.membrane, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    theta = math.radians(31.9)  # BRIEF §4: the pin-jointed centre angle at 10 %
    s = math.sqrt(2)
    A = np.diag([math.cos(theta) * s, math.sin(theta) * s, 1.0])
    u.interpolate(lambda x: (A - np.eye(3)) @ x)
    f = fiber_angle_field(pm, u)
    np.testing.assert_allclose(_crossing_values(pm, f), 2 * 31.9, atol=1e-9)


def test_numpy_angle_is_the_expressions(msh_file, comm):
    """The field (numpy, from the corners) against the UFL expression interpolated at the
    cell centres, on a random non-affine displacement with lift: the same angle to
    round-off on every local cell, owned and ghost."""
    from dolfinx_preform import compat
    from dolfinx_preform.post.fiber_angle import fiber_angle_expression, fiber_angle_values

    pm = load_preform(msh_file(2.0, 1.0, 0.25), comm)
    mesh = pm.membrane
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    rng = np.random.default_rng(7)
    X = V.tabulate_dof_coordinates()
    u.x.array[:] = (0.05 * rng.standard_normal(X.shape) + 0.1 * X[:, [1, 0, 0]]).ravel()
    u.x.scatter_forward()  # each rank draws its own ghosts: take the owners' values
    D0 = fem.functionspace(mesh, ("DG", 0))
    ref = fem.Function(D0)
    ref.interpolate(
        fem.Expression(fiber_angle_expression(mesh, u), compat.interpolation_points(D0))
    )
    got = fiber_angle_values(mesh, u)
    want = ref.x.array[D0.dofmap.list[:, 0]]
    assert np.ptp(got) > 10.0  # the displacement does change the angles
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
    f = fiber_angle_field(pm, u)
    crossing = pm.membrane_cells.find(tags.CROSSING_SHELL)
    np.testing.assert_array_equal(f.x.array[D0.dofmap.list[crossing, 0]], got[crossing])
