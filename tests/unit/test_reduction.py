"""The constraint subspace u = S ũ (``solver/reduction.py``) on a symmetric grid of nodes.

The nodes of an n × n grid on [0, L]², numbered row by row, under the two diagonal
mirrors (about x = y and x + y = L, the maps of the checkerboard's exact symmetries),
with the centre held in plane: the same constraints as the drape's ``impose_symmetry``.
Serial and under ``mpiexec -n 2`` (the nodes split between the ranks in order).
"""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.solver.reduction import Reduction, column_owners, orbits

M_DIAG = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, 1]])  # mirror about x = y
M_ANTI = np.array([[0.0, -1, 0], [-1, 0, 0], [0, 0, 1]])  # mirror about x + y = L


def grid_constraints(n: int):
    """Pairs (a, b), a ≥ b, with u_a = M u_b for both mirrors, and the centre's in-plane
    dofs (n odd)."""
    i, j = np.divmod(np.arange(n * n), n)  # row i (y), column j (x)
    images = {"diag": j * n + i, "anti": (n - 1 - j) * n + (n - 1 - i)}
    pairs, maps = [], []
    for name, M in (("diag", M_DIAG), ("anti", M_ANTI)):
        img = images[name]
        b = np.flatnonzero(img >= np.arange(n * n))
        pairs.append(np.stack([img[b], b], axis=1))
        maps.append(np.broadcast_to(M, (len(b), 3, 3)))
    c = (n * n) // 2
    return np.concatenate(pairs), np.concatenate(maps), np.array([3 * c, 3 * c + 1])


def dense_constraints(n_nodes, pairs, maps, zero):
    """The constraint rows C (u_a − M u_b = 0, u_d = 0) as one dense matrix."""
    rows = []
    for (a, b), M in zip(pairs, maps, strict=True):
        C = np.zeros((3, 3 * n_nodes))
        C[:, 3 * a : 3 * a + 3] += np.eye(3)
        C[:, 3 * b : 3 * b + 3] -= M
        rows.append(C)
    for d in zero:
        e = np.zeros((1, 3 * n_nodes))
        e[0, d] = 1.0
        rows.append(e)
    return np.concatenate(rows)


def split(n_nodes: int, size: int) -> list[int]:
    return [len(p) for p in np.array_split(np.arange(n_nodes), size)]


def dense_S(red: Reduction) -> np.ndarray:
    """S as a dense array on every rank (rows and columns in global order)."""
    S = red.S
    r0, r1 = S.getOwnershipRange()
    local = np.zeros((r1 - r0, red.n_reduced))
    for r in range(r0, r1):
        cols, vals = S.getRow(r)
        local[r - r0, cols] = vals
    return np.concatenate(S.getComm().tompi4py().allgather(local))


@pytest.mark.parametrize("n", [5, 9])
def test_the_subspace_is_the_null_space_of_the_constraints(n):
    """S's columns are orthonormal and span exactly the null space of the constraints:
    its dimension is the dense matrix's nullity, and every S ũ meets every constraint.
    Counted by hand for n = 5: 25 nodes, 16 of them on neither diagonal (4 orbits of
    four, 3 dofs each), 8 on one diagonal only (4 orbits of two, moving along it and in
    z: 2 dofs each), the centre in z only: 12 + 8 + 1 = 21."""
    comm = MPI.COMM_WORLD
    pairs, maps, zero = grid_constraints(n)
    red = Reduction(comm, split(n * n, comm.size), pairs, maps, zero)
    C = dense_constraints(n * n, pairs, maps, zero)
    nullity = 3 * n * n - np.linalg.matrix_rank(C)
    assert red.n_reduced == nullity
    if n == 5:
        assert nullity == 21
    S = dense_S(red)
    np.testing.assert_allclose(S.T @ S, np.eye(red.n_reduced), atol=1e-14)
    assert np.abs(C @ S).max() < 1e-14
    red.destroy()


def _project(red: Reduction, v: np.ndarray):
    """S Sᵀ v through the PETSc vectors (v global, the same on every rank), gathered on
    every rank; and the work vectors (x, xr), for reuse and destruction."""
    x = red.S.createVecLeft()
    r0, r1 = x.getOwnershipRange()
    x.array[:] = v[r0:r1]
    xr = red.create_vector()
    red.restrict(x, xr)
    red.expand(xr, x)
    return np.concatenate(red.S.getComm().tompi4py().allgather(x.array_r.copy())), (x, xr)


def test_projection_and_parallel_layout_do_not_depend_on_the_rank_count():
    """The projector S Sᵀ applied through the PETSc vectors (restrict, expand) is the
    same at every rank count: serial on each rank against the communicator's layout.
    A symmetric vector is left as it is; any vector lands on the subspace."""
    comm = MPI.COMM_WORLD
    n = 7
    pairs, maps, zero = grid_constraints(n)
    par = Reduction(comm, split(n * n, comm.size), pairs, maps, zero)
    ser = Reduction(MPI.COMM_SELF, [n * n], pairs, maps, zero)
    P = dense_S(ser) @ dense_S(ser).T
    rng = np.random.default_rng(7)
    v = rng.standard_normal(3 * n * n)  # the same on every rank
    got, work = _project(par, v)
    np.testing.assert_allclose(got, P @ v, atol=1e-13)
    C = dense_constraints(n * n, pairs, maps, zero)
    assert np.abs(C @ got).max() < 1e-13
    sym = P @ v
    again, more = _project(par, sym)
    np.testing.assert_allclose(again, sym, atol=1e-13)
    for m in (par, ser, *work, *more):
        m.destroy()


def test_orbits_follow_the_maps():
    """Every node moves as T_n times its representative, the smallest node of its orbit,
    and every pair either holds through the T's (a tree edge of the orbit) or is one of
    the orbit's closures C u_rep = 0 (a cycle, or a node on a mirror line)."""
    pairs, maps, _ = grid_constraints(5)
    rep, T, closures = orbits(25, pairs, maps)
    assert rep[24] == 0  # the corner (L, L) is (0, 0) under the anti mirror
    np.testing.assert_array_equal(T[24], M_ANTI)
    assert rep[4] == 4 and rep[20] == 4  # (L, 0) and (0, L), on the anti diagonal
    np.testing.assert_array_equal(T[20], M_DIAG)
    assert rep[12] == 12 and len(closures[12]) == 2  # the centre: fixed by both mirrors
    for (a, b), M in zip(pairs, maps, strict=True):
        assert rep[a] == rep[b]
        gap = T[a] - M @ T[b]
        if np.abs(gap).max() > 0:
            assert any(np.array_equal(gap, C) or np.array_equal(-gap, C) for C in closures[rep[a]])
    assert sum(len(v) for v in closures.values()) == len(pairs) - (25 - len(np.unique(rep)))


def test_an_orbit_s_columns_go_to_the_rank_of_its_smallest_preferred_node():
    """Six nodes on two ranks (three each), in the orbits {0, 3}, {1, 4}, {2} and {5}:
    by default an orbit belongs to the rank owning its representative (its smallest
    node); with preferred nodes, to the rank owning its smallest preferred node."""
    rep = np.array([0, 1, 2, 0, 1, 5])
    reps, starts = np.unique(rep), np.array([0, 3, 6])
    np.testing.assert_array_equal(column_owners(rep, reps, starts), [0, 0, 0, 1])
    np.testing.assert_array_equal(column_owners(rep, reps, starts, [3]), [1, 0, 0, 1])
    np.testing.assert_array_equal(column_owners(rep, reps, starts, [5, 4, 3]), [1, 1, 0, 1])
    np.testing.assert_array_equal(column_owners(rep, reps, starts, [4, 1]), [0, 0, 0, 1])


def test_preferred_owners_move_columns_not_the_subspace():
    """Columns given to other ranks (every orbit to the rank of its largest node) span
    the same subspace: the projector S Sᵀ is the default layout's."""
    comm = MPI.COMM_WORLD
    n = 7
    pairs, maps, zero = grid_constraints(n)
    rep, _, _ = orbits(n * n, pairs, maps)
    largest = [int(np.flatnonzero(rep == r).max()) for r in np.unique(rep)]
    with pytest.raises(ValueError, match=r"owners: node indices must be in \[0, 49\)"):
        Reduction(comm, split(n * n, comm.size), pairs, maps, zero, owners=[49])
    moved = Reduction(comm, split(n * n, comm.size), pairs, maps, zero, owners=largest)
    ser = Reduction(MPI.COMM_SELF, [n * n], pairs, maps, zero)
    P = dense_S(ser) @ dense_S(ser).T
    v = np.random.default_rng(3).standard_normal(3 * n * n)
    got, work = _project(moved, v)
    np.testing.assert_allclose(got, P @ v, atol=1e-13)
    # the columns did move: this rank owns those of the orbits whose largest node it owns
    dims = {}
    Sd = dense_S(ser)
    for col in range(Sd.shape[1]):
        node = int(np.flatnonzero(Sd[:, col])[0]) // 3
        dims[int(rep[node])] = dims.get(int(rep[node]), 0) + 1
    starts = np.concatenate([[0], np.cumsum(split(n * n, comm.size))])
    lo, hi = starts[comm.rank], starts[comm.rank + 1]
    mine = sum(d for r, d in dims.items() if lo <= largest[list(np.unique(rep)).index(r)] < hi)
    assert moved.S.getLocalSize()[1] == mine
    for m in (moved, ser, *work):
        m.destroy()
