"""DOLFINx-version differences, and nothing else.

Every call whose signature differs between the DOLFINx releases the product supports
lives here (BRIEF §5): 0.11 from PyPI (``dolfinx-solver-real``) and Debian trixie's 0.9
(``python3-dolfinx``, Python 3.13, petsc4py 3.22; the Docker image and the CI stage
``scripts/ci_debian.sh`` run the tests on it). Importing this module imports DOLFINx
(``dolfinx_solver`` first, where it is installed, so that MPI is initialised ahead of the
compiled bindings).
"""

from __future__ import annotations

import contextlib

with contextlib.suppress(ImportError):  # the PyPI wheel; Debian's dolfinx has no such module
    import dolfinx_solver  # noqa: F401

import basix.ufl
import dolfinx
import dolfinx.mesh
import numpy as np
import ufl

__all__ = [
    "DOLFINX_VERSION",
    "coordinate_element",
    "create_mesh",
    "create_vector",
    "geometry_dofmap",
    "gmsh_cell_permutation",
    "interpolation_points",
]

DOLFINX_VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])

_GMSH_CELLS = {1: ("interval", 2), 3: ("quadrilateral", 4)}


def coordinate_element(gmsh_type: int, gdim: int = 3) -> ufl.Mesh:
    """The P1 UFL coordinate domain of a gmsh element type (1 line, 3 quad) in ``gdim``."""
    cell, _ = _GMSH_CELLS[gmsh_type]
    return ufl.Mesh(basix.ufl.element("Lagrange", cell, 1, shape=(gdim,), dtype=np.float64))


def gmsh_cell_permutation(gmsh_type: int) -> list[int]:
    """``p`` such that ``cell_dolfinx[i] = cell_gmsh[p[i]]``."""
    try:
        from dolfinx.io import gmsh as gmshio  # 0.10 and later
    except ImportError:  # 0.9
        from dolfinx.io import gmshio

    cell, n = _GMSH_CELLS[gmsh_type]
    return list(gmshio.cell_perm_array(dolfinx.mesh.to_type(cell), n))


def create_mesh(comm, cells: np.ndarray, x: np.ndarray, domain: ufl.Mesh, partitioner=None):
    """``dolfinx.mesh.create_mesh`` (argument order changed after 0.9)."""
    if DOLFINX_VERSION >= (0, 10):
        return dolfinx.mesh.create_mesh(comm, cells, domain, x, partitioner=partitioner)
    return dolfinx.mesh.create_mesh(comm, cells, x, domain, partitioner=partitioner)


def shared_facet_partitioner():
    """A cell partitioner that ghosts the cells across each rank's boundary facets
    (``GhostMode.shared_facet``; 0.10 on also take the facet-to-cell link count, 2 for a
    manifold without branches)."""
    gm = dolfinx.mesh.GhostMode.shared_facet
    if DOLFINX_VERSION >= (0, 10):
        return dolfinx.mesh.create_cell_partitioner(gm, 2)
    return dolfinx.mesh.create_cell_partitioner(gm)


def assemble_matrix_unrolled(A, form) -> None:
    """Add the bilinear ``form`` into the PETSc matrix ``A`` through its local-to-global
    map, blocked dofs unrolled (A may be a local submatrix of a monolithic matrix); no
    Dirichlet rows. The packing helpers moved from ``dolfinx.cpp.fem`` (0.9) to
    ``dolfinx.fem`` (0.10 on)."""
    import dolfinx.cpp as _cpp
    import dolfinx.fem as fem

    if DOLFINX_VERSION >= (0, 10):
        consts, coeffs = fem.pack_constants(form), fem.pack_coefficients(form)
    else:
        consts = _cpp.fem.pack_constants(form._cpp_object)
        coeffs = _cpp.fem.pack_coefficients(form._cpp_object)
    _cpp.fem.petsc.assemble_matrix(A, form._cpp_object, consts, coeffs, [], True)


def geometry_dofmap(mesh) -> np.ndarray:
    """(num_cells, nodes_per_cell) geometry dofmap (``dofmaps[0]`` from 0.10 on)."""
    if DOLFINX_VERSION >= (0, 10):
        return mesh.geometry.dofmaps[0]
    return mesh.geometry.dofmap


def create_vector(V, form=None):
    """A ghosted PETSc vector of space V (0.11: from V; 0.9: from a linear form)."""
    import dolfinx.fem.petsc as fp

    if DOLFINX_VERSION >= (0, 10):
        return fp.create_vector(V)
    return fp.create_vector(form)


def interpolation_points(V) -> np.ndarray:
    """Reference interpolation points of space V's element (a method in 0.9, a property
    from 0.10 on), for ``fem.Expression``."""
    if DOLFINX_VERSION >= (0, 10):
        return V.element.interpolation_points
    return V.element.interpolation_points()
