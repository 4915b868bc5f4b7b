"""The compat layer gives the same answers on DOLFINx 0.9 (Debian) and 0.11 (PyPI)."""

import dolfinx.fem as fem
import numpy as np
import ufl

from dolfinx_preform import compat

from ..conftest import one_quad_mesh


def test_interpolation_points_of_dg0_and_p1(comm):
    mesh = one_quad_mesh(comm)
    D0 = fem.functionspace(mesh, ("DG", 0))
    # DG0 on the reference square: its one point is the centre
    np.testing.assert_allclose(compat.interpolation_points(D0), [[0.5, 0.5]])
    V = fem.functionspace(mesh, ("Lagrange", 1))
    pts = compat.interpolation_points(V)  # the four vertices of the reference square
    np.testing.assert_allclose(sorted(map(tuple, pts)), [(0, 0), (0, 1), (1, 0), (1, 1)])
    # an Expression at those points interpolates x exactly
    f = fem.Function(V)
    f.interpolate(fem.Expression(ufl.SpatialCoordinate(mesh)[0], pts))
    X = V.tabulate_dof_coordinates()
    np.testing.assert_allclose(f.x.array, X[:, 0], atol=1e-14)


def test_vector_and_geometry_dofmap(comm):
    mesh = one_quad_mesh(comm)
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    L = fem.form(ufl.inner(ufl.as_vector([1.0, 1.0, 1.0]), ufl.TestFunction(V)) * ufl.dx)
    b = compat.create_vector(V, L)
    im = V.dofmap.index_map
    assert b.getLocalSize() == 3 * im.size_local
    assert b.getSize() == 3 * im.size_global == 12
    dm = compat.geometry_dofmap(mesh)
    assert dm.shape == (mesh.topology.index_map(2).size_local, 4)
    assert compat.DOLFINX_VERSION in ((0, 9), (0, 10), (0, 11))
