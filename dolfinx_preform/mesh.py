"""Load a preform ``.msh`` into DOLFINx: a membrane mesh and a tow mesh over one node set.

From one gmsh model (a file, or the current in-memory model) two DOLFINx meshes are made,
both with geometric dimension 3:

* the **membrane**: the quadrilaterals of the physical group ``shells`` (transition
  medium), with cell tags (crossing / plain shell, :mod:`.tags`) and facet tags (the
  clamped ends and free edges);
* the **tows**: the 2-node lines of the physical groups ``tows_plus`` and
  ``tows_minus``, with the family as cell tag.

Both are created from the same node array, so a node keeps its gmsh index in both
(``mesh.geometry.input_global_indices``): that is what :mod:`.coupling` joins them by.
Nodes that lie on no tow are simply absent from the tow mesh. The model is read on one
rank and the meshes are distributed by DOLFINx; no rank keeps global-size arrays after
loading.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from . import (
    compat,
    tags,
)
from .exceptions import InputError

import dolfinx  # isort: skip
import dolfinx.cpp  # isort: skip
from dolfinx.io import distribute_entity_data  # isort: skip
from dolfinx.mesh import MeshTags, meshtags_from_entities  # isort: skip

__all__ = ["PreformMesh", "load_preform", "read_gmsh_arrays"]

#: The environment variable that sets PT-SCOTCH's thread count (SCOTCH 7); the meshes are
#: partitioned with one thread, so that a partition is the same on every run
#: (:func:`load_preform`).
SCOTCH_THREADS = "SCOTCH_PTHREAD_NUMBER"

_GMSH_QUAD = 3
_GMSH_LINE = 1


@dataclass
class PreformMesh:
    """A preform in DOLFINx.

    Attributes:
        membrane: quadrilateral mesh (tdim 2, gdim 3) of the transition medium.
        tows: interval mesh (tdim 1, gdim 3) of the tow segments.
        membrane_cells: cell tags ``tags.CROSSING_SHELL`` / ``tags.PLAIN_SHELL``.
        membrane_facets: facet tags ``tags.CLAMP_LEFT`` ... ``tags.FREE_TOP``.
        tow_cells: cell tags ``tags.TOW_PLUS`` / ``tags.TOW_MINUS``.
        num_nodes: number of nodes of the gmsh model (the shared node set).
        physical_groups: ``name -> (dim, tag)`` of the model.
    """

    membrane: dolfinx.mesh.Mesh
    tows: dolfinx.mesh.Mesh
    membrane_cells: MeshTags
    membrane_facets: MeshTags
    tow_cells: MeshTags
    num_nodes: int
    physical_groups: dict[str, tuple[int, int]]

    @property
    def comm(self):
        return self.membrane.comm

    def counts(self) -> dict[str, int]:
        """Global numbers of shells, trusses, nodes (membrane and tow meshes)."""
        m, t = self.membrane, self.tows
        return {
            "shells": m.topology.index_map(2).size_global,
            "trusses": t.topology.index_map(1).size_global,
            "membrane_nodes": m.geometry.index_map().size_global,
            "tow_nodes": t.geometry.index_map().size_global,
        }


@dataclass
class _Arrays:
    x: np.ndarray
    quads: np.ndarray
    quad_tags: np.ndarray
    lines: np.ndarray
    line_tags: np.ndarray
    edges: np.ndarray
    edge_tags: np.ndarray
    physical_groups: dict[str, tuple[int, int]]


def read_gmsh_arrays(model) -> _Arrays:
    """Arrays of the current gmsh model (0-based node indices, gmsh corner order)."""
    node_tags, coords, _ = model.mesh.getNodes()
    order = np.argsort(node_tags)
    node_tags = node_tags[order]
    x = coords.reshape(-1, 3)[order]

    def index(t):
        return np.searchsorted(node_tags, t).astype(np.int64)

    groups = {}
    for dim, ptag in model.getPhysicalGroups():
        groups[model.getPhysicalName(dim, ptag)] = (dim, ptag)

    def elements(name, etype, nper, value_from_entity):
        if name not in groups:
            return np.empty((0, nper), np.int64), np.empty(0, np.int32)
        dim, ptag = groups[name]
        conn, vals = [], []
        for ent in model.getEntitiesForPhysicalGroup(dim, ptag):
            types, _, enodes = model.mesh.getElements(dim, ent)
            for t, en in zip(types, enodes, strict=True):
                if t != etype:
                    raise InputError(
                        f"mesh.{name}",
                        f"gmsh element type {t} found: must be {nper}-node elements only",
                    )
                c = index(en).reshape(-1, nper)
                conn.append(c)
                vals.append(np.full(len(c), ent if value_from_entity else ptag, np.int32))
        if not conn:
            return np.empty((0, nper), np.int64), np.empty(0, np.int32)
        return np.concatenate(conn), np.concatenate(vals)

    if tags.SHELL_GROUP not in groups:
        raise InputError("mesh", f"no physical group '{tags.SHELL_GROUP}': must have the shells")
    quads, quad_tags = elements(tags.SHELL_GROUP, _GMSH_QUAD, 4, True)
    lines, line_tags = [], []
    for name in tags.TOW_NAMES.values():
        c, v = elements(name, _GMSH_LINE, 2, False)
        lines.append(c)
        line_tags.append(v)
    edges, edge_tags = [], []
    for name in tags.EDGE_NAMES.values():
        c, v = elements(name, _GMSH_LINE, 2, False)
        edges.append(c)
        edge_tags.append(v)
    return _Arrays(
        x=x,
        quads=quads,
        quad_tags=quad_tags,
        lines=np.concatenate(lines),
        line_tags=np.concatenate(line_tags),
        edges=np.concatenate(edges),
        edge_tags=np.concatenate(edge_tags),
        physical_groups=groups,
    )


def _read_file(path: Path) -> _Arrays:
    from .geometry.gmsh_model import gmsh_session

    with gmsh_session() as gmsh:
        try:
            gmsh.open(str(path))
        except Exception as e:  # gmsh raises a bare Exception with its own log line
            raise InputError("mesh", f"{path}: gmsh cannot read it ({e})") from None
        try:
            return read_gmsh_arrays(gmsh.model)
        finally:
            gmsh.model.remove()


def _renumber(data: _Arrays) -> _Arrays:
    """Number the tow nodes first, then the membrane-only nodes; drop unused nodes.

    DOLFINx's entity-data distribution assumes that a mesh's input node indices are
    ``0 .. num_nodes - 1``; with tow nodes first this holds for the tow mesh (which lacks
    the nodes on no tow) as well as for the membrane, and both keep one numbering.
    """
    on_quad = np.zeros(len(data.x), bool)
    on_quad[data.quads.ravel()] = True
    on_tow = np.zeros(len(data.x), bool)
    on_tow[data.lines.ravel()] = True
    if np.any(on_tow & ~on_quad):
        raise InputError("mesh", "a tow node is on no shell: every tow node must be a shell node")
    order = np.concatenate([np.flatnonzero(on_tow), np.flatnonzero(on_quad & ~on_tow)])
    new = np.full(len(data.x), -1, np.int64)
    new[order] = np.arange(len(order))
    return _Arrays(
        x=data.x[order],
        quads=new[data.quads],
        quad_tags=data.quad_tags,
        lines=new[data.lines],
        line_tags=data.line_tags,
        edges=new[data.edges],
        edge_tags=data.edge_tags,
        physical_groups=data.physical_groups,
    )


def _tags(mesh, dim, entities, values) -> MeshTags:
    local_entities, local_values = distribute_entity_data(
        mesh, dim, np.ascontiguousarray(entities, dtype=np.int64), values.astype(np.int32)
    )
    mesh.topology.create_connectivity(dim, mesh.topology.dim)
    adj = dolfinx.graph.adjacencylist(local_entities)
    return meshtags_from_entities(mesh, dim, adj, local_values.astype(np.int32, copy=False))


def load_preform(
    source: str | os.PathLike | None = None,
    comm: MPI.Comm = MPI.COMM_WORLD,
    rank: int = 0,
    ghost_facets: bool = False,
) -> PreformMesh:
    """Make the membrane and tow meshes of a preform.

    Args:
        source: a ``.msh`` file, or ``None`` to read the current gmsh model (which must
            exist on ``rank``, e.g. from :func:`~.geometry.checkerboard_model`).
        comm: the communicator the meshes live on.
        rank: the rank that reads the model.
        ghost_facets: partition the membrane with ``GhostMode.shared_facet`` (each rank
            also holds the cells across its boundary facets), which interior-facet
            integrals need (:mod:`.materials.bending`); DOLFINx's default is no ghosts.
    """
    data, error = None, None
    if comm.rank == rank:
        try:
            if source is None:
                import gmsh

                data = read_gmsh_arrays(gmsh.model)
            else:
                path = Path(source)
                if not path.is_file():
                    raise InputError("mesh", f"{path}: no such file (must be a gmsh .msh file)")
                if not os.access(path, os.R_OK):
                    raise InputError("mesh", f"{path}: not readable")
                data = _read_file(path)
            if len(data.quads) == 0:
                raise InputError("mesh", "the 'shells' group has no quads: must have >= 1")
            if len(data.lines) == 0:
                raise InputError("mesh", "no tow segments: tows_plus or tows_minus needed")
        except InputError as e:
            error = e
    error = comm.bcast(error, root=rank)
    if error is not None:
        raise error

    if comm.rank == rank:
        data = _renumber(data)
        meta = (len(data.x), data.physical_groups)
        x = data.x
        quads = data.quads[:, compat.gmsh_cell_permutation(_GMSH_QUAD)]
        lines = data.lines
    else:
        meta = None
        x = np.empty((0, 3))
        quads = np.empty((0, 4), np.int64)
        lines = np.empty((0, 2), np.int64)
    num_nodes, groups = comm.bcast(meta, root=rank)

    # PT-SCOTCH, DOLFINx's partitioner on both stacks, runs threads unless told otherwise;
    # Debian's build (DOLFINx 0.9) then does not always return the same partition: 14 of
    # 240 builds of the reduced drape's blank at two ranks swapped the ranks' halves
    # (measured), so two runs of one case parted in the last digits and could take other
    # step paths. One thread: 240 of 240 the same, set here after DOLFINx's import, and
    # after three partitions with threads in the same process (SCOTCH reads it at each
    # call: measured). A value the user set is kept.
    os.environ.setdefault(SCOTCH_THREADS, "1")
    partitioner = None
    if ghost_facets and comm.size > 1:
        partitioner = compat.shared_facet_partitioner()
    membrane = compat.create_mesh(
        comm, quads, x, compat.coordinate_element(_GMSH_QUAD), partitioner=partitioner
    )
    tows = compat.create_mesh(comm, lines, x, compat.coordinate_element(_GMSH_LINE))

    def mine(a, n):
        return a if comm.rank == rank else np.empty((0, n), np.int64)

    def vals(a):
        return a if comm.rank == rank else np.empty(0, np.int32)

    membrane_cells = _tags(membrane, 2, mine(quads, 4), vals(data.quad_tags if data else None))
    membrane_facets = _tags(
        membrane, 1, mine(data.edges if data else None, 2), vals(data.edge_tags if data else None)
    )
    tow_cells = _tags(tows, 1, mine(lines, 2), vals(data.line_tags if data else None))
    membrane_cells.name, membrane_facets.name, tow_cells.name = (
        "shell_kind",
        "edges",
        "tow_family",
    )
    return PreformMesh(
        membrane=membrane,
        tows=tows,
        membrane_cells=membrane_cells,
        membrane_facets=membrane_facets,
        tow_cells=tow_cells,
        num_nodes=num_nodes,
        physical_groups=groups,
    )
