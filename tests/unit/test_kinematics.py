"""Hencky strain in closed form and the truss strain, checked on one-cell meshes."""

import dolfinx.fem as fem
import numpy as np
import pytest
import scipy.linalg

from dolfinx_preform import compat
from dolfinx_preform.kinematics import (
    hencky_strain,
    membrane_frame,
    right_cauchy_green,
    truss_strain,
)

from ..conftest import one_quad_mesh


def _eval_at_centre(mesh, expr, shape):
    e = fem.Expression(expr, np.array([[0.5, 0.5]]))
    n = mesh.topology.index_map(mesh.topology.dim).size_local
    vals = e.eval(mesh, np.arange(n, dtype=np.int32))
    return vals.reshape(n, *shape)


CASES = [
    np.eye(3),  # undeformed: E = 0 (series branch at s = 0)
    np.diag([1.0 + 1e-4, 1.0 - 2e-4, 1.0]),  # tiny strain: series branch
    np.diag([1.25, 0.45, 1.0]),  # the central zone's compaction (issue 3): stretch 0.45
    np.array([[1.1, 0.4, 0], [-0.2, 0.6, 0], [0.3, 0.1, 1.0]]),  # shear + out of plane
    np.diag([1.02, 0.02, 1.0]),  # nearly flattened: s -> 1
]


@pytest.mark.parametrize("A", CASES)
def test_hencky_closed_form_matches_matrix_log(comm, A):
    mesh = one_quad_mesh(comm)
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    u.interpolate(lambda x: (A - np.eye(3)) @ x)
    frame = membrane_frame(mesh)
    C = right_cauchy_green(u, frame)
    vals = _eval_at_centre(mesh, hencky_strain(C), (2, 2))
    if vals.size:
        Cn = A[:, :2].T @ A[:, :2]
        expected = 0.5 * scipy.linalg.logm(Cn).real
        np.testing.assert_allclose(vals[0], expected, rtol=1e-12, atol=1e-13)


def test_truss_strain_is_exact_under_rotation(comm):
    x = np.array([[0.0, 0, 0], [0.3, 0.4, 0.0]])  # length 0.5
    cells = np.array([[0, 1]], dtype=np.int64)
    if comm.rank != 0:
        x, cells = np.empty((0, 3)), np.empty((0, 2), np.int64)
    mesh = compat.create_mesh(comm, cells, x, compat.coordinate_element(1))
    V = fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    u = fem.Function(V)
    c, s = np.cos(1.1), np.sin(1.1)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])  # 63° rotation, then 1e-3 stretch
    u.interpolate(lambda x: (1.001 * R - np.eye(3)) @ x)
    e = fem.Expression(truss_strain(mesh, u), np.array([[0.5]]))
    n = mesh.topology.index_map(1).size_local
    vals = e.eval(mesh, np.arange(n, dtype=np.int32)).ravel()
    np.testing.assert_allclose(vals, 0.5 * (1.001**2 - 1), rtol=1e-12)


def test_frame_is_orthonormal_and_along_x(comm):
    mesh = one_quad_mesh(comm)
    A = _eval_at_centre(mesh, membrane_frame(mesh), (3, 2))
    if A.size:
        np.testing.assert_allclose(A[0], [[1, 0], [0, 1], [0, 0]], atol=1e-15)
