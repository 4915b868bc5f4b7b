"""Coupling of the tow mesh into the membrane system: the injection matrix P.

The tow and membrane meshes share their nodes (:mod:`.mesh`) but are distributed by
DOLFINx independently, so a tow dof and the membrane dof of the same node may live on
different ranks and have unrelated global numbers. P joins them:

    u_t = P u_s,    F = F_s + Pᵀ F_t,    J = J_s + Pᵀ J_t P,

a (tow dofs) × (membrane dofs) PETSc matrix with one 1 per row. It is built without any
array of global size: each node's membrane dof is posted to a *directory* rank (the
owner of the node's input index in a block partition of ``0 .. num_nodes − 1``), and
each tow rank asks the directory for its nodes' membrane dofs, with two all-to-all
exchanges. Cost and memory per rank are proportional to the rank's own dofs.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from . import compat

from petsc4py import PETSc  # isort: skip

__all__ = ["injection_matrix", "owned_node_input_indices"]


def owned_node_input_indices(V) -> np.ndarray:
    """Input (shared) node index of each owned dof block of a P1 space ``V``.

    For P1 Lagrange on a P1 geometry the cell dofs and the cell geometry nodes follow
    the same reference-vertex order, so cell by cell dof k is geometry node k.
    """
    mesh = V.mesh
    n_owned = V.dofmap.index_map.size_local
    n_local = n_owned + V.dofmap.index_map.num_ghosts
    node_of_dof = np.empty(n_local, dtype=np.int64)
    node_of_dof[V.dofmap.list.ravel()] = compat.geometry_dofmap(mesh).ravel()
    return mesh.geometry.input_global_indices[node_of_dof[:n_owned]].astype(np.int64)


def _directory_rank(g: np.ndarray, num_nodes: int, size: int) -> np.ndarray:
    return (g * size) // num_nodes


def _alltoallv(comm: MPI.Comm, dest: np.ndarray, data: np.ndarray) -> np.ndarray:
    """Send ``data[k]`` (int64 rows) to rank ``dest[k]``; return what arrives here."""
    order = np.argsort(dest, kind="stable")
    data = np.ascontiguousarray(data[order])
    width = 1 if data.ndim == 1 else data.shape[1]
    send_counts = np.bincount(dest, minlength=comm.size).astype(np.int64)
    recv_counts = np.empty_like(send_counts)
    comm.Alltoall(send_counts, recv_counts)
    recv = np.empty((int(recv_counts.sum()), *data.shape[1:]), dtype=np.int64)
    comm.Alltoallv(
        (data, send_counts * width, MPI.INT64_T), (recv, recv_counts * width, MPI.INT64_T)
    )
    return recv, order, send_counts, recv_counts


def injection_matrix(V_tow, V_membrane, num_nodes: int) -> PETSc.Mat:
    """P with ``u_tow = P u_membrane`` for P1 vector spaces over a shared node set.

    Args:
        V_tow: P1 vector space on the tow mesh.
        V_membrane: P1 vector space on the membrane mesh, same block size.
        num_nodes: number of nodes of the shared node set (input indices are below it).

    Returns:
        An MPIAIJ matrix of global size (bs·n_tow_nodes) × (bs·n_membrane_nodes) whose
        row layout is V_tow's owned dofs and column layout V_membrane's.
    """
    comm = V_membrane.mesh.comm
    bs = V_membrane.dofmap.index_map_bs
    if V_tow.dofmap.index_map_bs != bs:
        raise ValueError("tow and membrane spaces must have the same block size")
    size = comm.size

    # Post (input index, global membrane block) to the directory.
    im_s = V_membrane.dofmap.index_map
    g_s = owned_node_input_indices(V_membrane)
    blocks_s = im_s.local_range[0] + np.arange(im_s.size_local, dtype=np.int64)
    posted, *_ = _alltoallv(
        comm, _directory_rank(g_s, num_nodes, size), np.stack([g_s, blocks_s], axis=1)
    )
    lo = (comm.rank * num_nodes + size - 1) // size  # first index this rank directs
    hi = ((comm.rank + 1) * num_nodes + size - 1) // size
    directory = np.full(hi - lo, -1, dtype=np.int64)
    directory[posted[:, 0] - lo] = posted[:, 1]

    # Ask the directory for the membrane block of each owned tow node.
    im_t = V_tow.dofmap.index_map
    g_t = owned_node_input_indices(V_tow)
    queries, order, send_counts, recv_counts = _alltoallv(
        comm, _directory_rank(g_t, num_nodes, size), g_t
    )
    answers = directory[queries - lo]
    if np.any(answers < 0):
        raise RuntimeError("a tow node has no membrane dof: the meshes do not share nodes")
    back = np.empty(len(order), dtype=np.int64)
    comm.Alltoallv((answers, recv_counts, MPI.INT64_T), (back, send_counts, MPI.INT64_T))
    col_block = np.empty_like(back)
    col_block[order] = back

    # One 1 per row: row bs·b_t + c, column bs·b_s + c.
    n_rows = bs * im_t.size_local
    cols = (bs * col_block[:, None] + np.arange(bs)[None, :]).ravel().astype(PETSc.IntType)
    indptr = np.arange(n_rows + 1, dtype=PETSc.IntType)
    P = PETSc.Mat().createAIJ(
        size=((n_rows, bs * im_t.size_global), (bs * im_s.size_local, bs * im_s.size_global)),
        csr=(indptr, cols, np.ones(n_rows, dtype=PETSc.ScalarType)),
        bsize=(bs, bs),
        comm=comm,
    )
    P.assemble()
    return P
