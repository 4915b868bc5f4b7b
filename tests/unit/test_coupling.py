"""The injection matrix P joining tow dofs to membrane dofs (serial and MPI)."""

import dolfinx.fem as fem
import numpy as np
import pytest

from dolfinx_preform import compat
from dolfinx_preform.coupling import injection_matrix, owned_node_input_indices
from dolfinx_preform.mesh import load_preform


@pytest.fixture
def system(msh_file, comm):
    pm = load_preform(msh_file(4.0, 2.0, 0.25), comm)
    Vs = fem.functionspace(pm.membrane, ("Lagrange", 1, (3,)))
    Vt = fem.functionspace(pm.tows, ("Lagrange", 1, (3,)))
    return pm, Vs, Vt, injection_matrix(Vt, Vs, pm.num_nodes)


def _geometry_function(V):
    """P1 function whose dof values are the geometry node coordinates, copied exactly."""
    f = fem.Function(V)
    bs = V.dofmap.index_map_bs
    vals = f.x.array.reshape(-1, bs)
    vals[V.dofmap.list.ravel()] = V.mesh.geometry.x[compat.geometry_dofmap(V.mesh).ravel()]
    return f


def test_P_maps_membrane_coordinates_onto_tow_coordinates_exactly(system):
    _, Vs, Vt, P = system
    xs, xt = _geometry_function(Vs), _geometry_function(Vt)
    y = fem.Function(Vt)
    P.mult(xs.x.petsc_vec, y.x.petsc_vec)
    n = Vt.dofmap.index_map.size_local * 3
    np.testing.assert_array_equal(y.x.array[:n], xt.x.array[:n])


def test_P_maps_an_interpolated_field(system):
    _, Vs, Vt, P = system

    def field(x):
        return np.stack([x[0] ** 2, np.sin(x[1]), x[0] * x[1]])

    fs, ft = fem.Function(Vs), fem.Function(Vt)
    fs.interpolate(field)
    ft.interpolate(field)
    y = fem.Function(Vt)
    P.mult(fs.x.petsc_vec, y.x.petsc_vec)
    n = Vt.dofmap.index_map.size_local * 3
    np.testing.assert_allclose(y.x.array[:n], ft.x.array[:n], rtol=0, atol=1e-12)


def test_P_structure(system, comm):
    pm, _, _, P = system
    assert P.getSize() == (3 * (pm.num_nodes - 2), 3 * pm.num_nodes)
    # one 1 per row
    ones_s = P.createVecRight()
    ones_s.set(1.0)
    row_sums = P.createVecLeft()
    P.mult(ones_s, row_sums)
    assert np.all(row_sums.array == 1.0)
    # Pᵀ 1 marks each membrane dof that carries a tow node once; the 2 corners (6 dofs)
    # carry none
    ones_t = P.createVecLeft()
    ones_t.set(1.0)
    col_sums = P.createVecRight()
    P.multTranspose(ones_t, col_sums)
    a = col_sums.array
    assert set(np.unique(a)) <= {0.0, 1.0}
    assert comm.allreduce(int((a == 0.0).sum())) == 6


def test_owned_node_input_indices_cover_the_node_set_once(system, comm):
    pm, Vs, Vt, _ = system
    for V, n in ((Vs, pm.num_nodes), (Vt, pm.num_nodes - 2)):
        g = np.concatenate(comm.allgather(owned_node_input_indices(V)))
        assert np.array_equal(np.sort(g), np.arange(n))
