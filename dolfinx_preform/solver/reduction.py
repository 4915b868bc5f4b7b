"""Exact linear constraints by elimination: Newton on a subspace u = S ũ.

A set of node-pair constraints u_a = M u_b (M orthogonal: the checkerboard's mirror
maps) and of zero dofs defines a linear subspace of the nodal displacements. Its nodes
fall into *orbits* (the connected components of the pair graph). Each orbit has a
representative r, the smallest global node index in it, and every node n of the orbit
moves as u_n = T_n u_r, with T_n the product of the maps along a path from r
(:func:`orbits`). Pairs that close a cycle, or that map a node onto itself (a node on a
mirror line), restrict u_r to the null space of (T_a − M T_b); a zero dof restricts it
to eᵢᵀ T_n u_r = 0. The null space B_r (3 × d, orthonormal, d ≤ 3) spans the orbit's
free motions, and the orbit's block of S is T_n B_r / √k for its k nodes: the columns of
S are orthonormal (Sᵀ S = I), so the reduced residual Sᵀ F has the norm of F on the
subspace and Newton's tolerances keep their meaning (lbf).

:class:`Reduction` holds S as a parallel PETSc AIJ matrix: rows are the full system's
dofs (3 per node, ranks owning consecutive nodes, as the membrane's vector space), and
an orbit's d columns belong to the rank owning its representative, or its smallest
preferred node (``owners``: the drape prefers the nodes each rank assembles the reduced
system at, so that Sᵀ J S's rows stay where they are assembled; at two ranks on the
thesis mesh that took a Newton iteration from 13 to 10 ms).
:class:`~.newton.NewtonSolver` solves F̃(ũ) = Sᵀ F(S ũ) = 0 with the Jacobian Sᵀ J S
(PETSc's PtAP): the system's own callbacks assemble F and J on the full vector, and the
LU factorisation works on the reduced matrix. On the drape's symmetric branch (the two
diagonal mirrors, hence the 180° rotation) the reduced system has a quarter of the
unknowns, and the mirror couplings no longer enter the matrix that is factorised.
Units: none (a change of unknowns).
"""

from __future__ import annotations

import numpy as np

from .. import compat  # noqa: F401

from petsc4py import PETSc  # isort: skip

__all__ = ["Reduction", "column_owners", "orbits"]


def orbits(n_nodes: int, pairs: np.ndarray, maps: np.ndarray):
    """The orbits of the pair graph on ``n_nodes`` nodes.

    Args:
        n_nodes: number of nodes (global indices 0 … n_nodes − 1).
        pairs: (m, 2) node pairs (a, b) with u_a = M u_b.
        maps: (m, 3, 3) orthogonal maps M.

    Returns:
        ``(rep, T, closures)``: per node its orbit's representative (the smallest node
        of the orbit) and T_n (n_nodes, 3, 3) with u_n = T_n u_rep; ``closures`` maps a
        representative to the list of 3 × 3 matrices C with C u_rep = 0 from the pairs
        that close cycles or map a node onto itself.
    """
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    maps = np.asarray(maps, float).reshape(-1, 3, 3)
    adj: list[list[tuple[int, int, bool]]] = [[] for _ in range(n_nodes)]
    for k, (a, b) in enumerate(pairs):
        adj[a].append((k, b, True))  # from a: u_b = Mᵀ u_a
        adj[b].append((k, a, False))  # from b: u_a = M u_b
    rep = np.full(n_nodes, -1, np.int64)
    T = np.zeros((n_nodes, 3, 3))
    closures: dict[int, list[np.ndarray]] = {}
    used = np.zeros(len(pairs), bool)
    for r in range(n_nodes):
        if rep[r] >= 0:
            continue
        rep[r], T[r] = r, np.eye(3)
        stack = [r]
        while stack:
            n = stack.pop()
            for k, other, from_a in adj[n]:
                if used[k]:
                    continue
                used[k] = True
                M = maps[k]
                Tn = M.T @ T[n] if from_a else M @ T[n]
                if rep[other] < 0:
                    rep[other], T[other] = r, Tn
                    stack.append(other)
                else:  # a cycle closes (or a node maps onto itself): T_other = Tn
                    closures.setdefault(r, []).append(T[other] - Tn)
    return rep, T, closures


def _null_space(C: np.ndarray) -> np.ndarray:
    """Orthonormal basis (3 × d) of the null space of the rows C (k × 3)."""
    if len(C) == 0:
        return np.eye(3)
    _, s, vt = np.linalg.svd(C)
    rank = int(np.sum(s > 1e-10 * max(1.0, s[0])))
    B = vt[rank:].T
    B[np.abs(B) < 1e-14] = 0.0
    return B


def column_owners(rep: np.ndarray, reps: np.ndarray, starts: np.ndarray, owners=()) -> np.ndarray:
    """The rank that owns each orbit's columns.

    Args:
        rep: each node's orbit representative (:func:`orbits`).
        reps: the representatives, sorted (``np.unique(rep)``).
        starts: (ranks + 1,) the first global node of each rank, then the node count.
        owners: preferred nodes (global): an orbit that has some goes to the rank owning
            the smallest of them; any other orbit to the rank owning its representative.

    Returns:
        (len(reps),) int: the owning rank per orbit.
    """
    at = np.asarray(reps, np.int64).copy()
    preferred = np.unique(np.asarray(owners, np.int64))
    if len(preferred) and not (0 <= preferred[0] and preferred[-1] < len(rep)):
        raise ValueError(f"owners: node indices must be in [0, {len(rep)})")
    if len(preferred):
        # the smallest preferred node of each orbit: the first in sorted order
        orbit_of, first = np.unique(np.asarray(rep)[preferred], return_index=True)
        at[np.searchsorted(reps, orbit_of)] = preferred[first]
    return np.searchsorted(starts, at, side="right") - 1


class Reduction:
    """The constraint subspace u = S ũ of the nodal displacements (see the module).

    Args:
        comm: the system's communicator.
        counts: nodes owned by each rank (ranks own consecutive global nodes).
        pairs, maps: the constraints u_a = M u_b (global nodes; the same on every rank).
        zero_dofs: global dofs (3 n + i) held at zero (the same on every rank).
        owners: global nodes (the same on every rank) whose owner should own their
            orbit's columns, e.g. the nodes a rank assembles the reduced system at
            (:class:`~.fundamental.FundamentalDomain`), so that its rows of Sᵀ J S
            stay on it. An orbit with none of them, or by default every orbit, belongs
            to the rank owning its representative. Serially the same columns.

    Collective.
    """

    def __init__(self, comm, counts, pairs, maps, zero_dofs=(), owners=()):
        counts = np.asarray(counts, np.int64)
        n_nodes = int(counts.sum())
        rank = comm.rank
        starts = np.concatenate([[0], np.cumsum(counts)])
        rep, T, closures = orbits(n_nodes, pairs, maps)
        zero = np.asarray(zero_dofs, np.int64)
        for dof in zero:
            n, i = divmod(int(dof), 3)
            closures.setdefault(int(rep[n]), []).append(T[n][i : i + 1])
        reps = np.unique(rep)
        size = np.bincount(rep, minlength=n_nodes)
        basis = {
            int(r): _null_space(np.concatenate(closures.get(int(r), [np.zeros((0, 3))])))
            for r in reps
        }
        owner = column_owners(rep, reps, starts, owners)
        dims = np.array([basis[int(r)].shape[1] for r in reps], np.int64)
        # columns: by the representative's owner, then by representative
        order = np.lexsort((reps, owner))
        offsets = np.zeros(len(reps), np.int64)
        offsets[order] = np.concatenate([[0], np.cumsum(dims[order])[:-1]])
        col0 = dict(zip(reps.tolist(), offsets.tolist(), strict=True))
        n_cols_local = int(dims[owner == rank].sum())
        self.n_reduced = int(dims.sum())
        self.n_full = 3 * n_nodes
        lo, hi = int(starts[rank]), int(starts[rank + 1])
        indptr, indices, values = [0], [], []
        for n in range(lo, hi):
            r = int(rep[n])
            block = T[n] @ basis[r] / np.sqrt(size[r])  # 3 × d
            cols = col0[r] + np.arange(block.shape[1])
            for i in range(3):
                nz = block[i] != 0.0
                indices.extend(cols[nz].tolist())
                values.extend(block[i, nz].tolist())
                indptr.append(len(indices))
        n_rows_local = 3 * (hi - lo)
        S = PETSc.Mat().createAIJ(
            size=((n_rows_local, self.n_full), (n_cols_local, self.n_reduced)),
            csr=(
                np.asarray(indptr, PETSc.IntType),
                np.asarray(indices, PETSc.IntType),
                np.asarray(values, PETSc.ScalarType),
            ),
            comm=comm,
        )
        S.assemble()
        self.S = S

    def create_vector(self) -> PETSc.Vec:
        """A zero reduced vector ũ."""
        v = self.S.createVecRight()
        v.set(0.0)
        return v

    def restrict(self, x: PETSc.Vec, xr: PETSc.Vec):
        """ũ = Sᵀ x: the coordinates of x's projection onto the subspace."""
        self.S.multTranspose(x, xr)

    def expand(self, xr: PETSc.Vec, x: PETSc.Vec):
        """x = S ũ (owned entries)."""
        self.S.mult(xr, x)

    def destroy(self):
        self.S.destroy()
