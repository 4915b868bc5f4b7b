"""Assembly on a fundamental domain (``solver/fundamental.py``): orbit weights of a grid's
cells, edges and diagonals under the checkerboard's exact symmetries, and the drape's
reduced residual and Jacobian assembled on a quarter of the blank against the whole.
Serial and under ``mpiexec -n 2``."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from dolfinx_preform import compat
from dolfinx_preform.cases.drape import EXACT_SYMMETRIES, SYMMETRIES, Drape
from dolfinx_preform.config import load_case
from dolfinx_preform.solver.fundamental import least_largest, orbit_weights

L = 4.0


def _maps():
    def plan_map(f):
        return lambda P: np.stack(f((P[..., 0], P[..., 1]), L, L), axis=-1)

    return [plan_map(SYMMETRIES[name][0]) for name in EXACT_SYMMETRIES]


def _grid_entities(n: int):
    """An n × n grid of squares on [0, L]²: its cells (4 corners), edges (2 ends) and the
    cells' two diagonals (2 ends each), as (m, k, 2) coordinate arrays."""
    h = L / n
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x0, y0 = (j * h).ravel(), (i * h).ravel()
    corners = [(x0, y0), (x0 + h, y0), (x0 + h, y0 + h), (x0, y0 + h)]
    cells = np.stack([np.stack(c, -1) for c in corners], axis=1)
    k, m = np.meshgrid(np.arange(n + 1), np.arange(n), indexing="ij")
    a, b = (m * h).ravel(), (k * h).ravel()
    horizontal = np.stack([np.stack([a, b], -1), np.stack([a + h, b], -1)], axis=1)
    vertical = np.stack([np.stack([b, a], -1), np.stack([b, a + h], -1)], axis=1)
    diagonals = np.concatenate([cells[:, [0, 2]], cells[:, [1, 3]]])
    return {"cells": cells, "edges": np.concatenate([horizontal, vertical]), "tows": diagonals}


def _brute_orbits(points: np.ndarray) -> list[set[int]]:
    """Orbits by matching every image against every entity (exact grid coordinates)."""
    keys = [frozenset(map(tuple, np.round(p, 9))) for p in points]
    index = {k: e for e, k in enumerate(keys)}
    assert len(index) == len(points)
    orbits, seen = [], set()
    for e, p in enumerate(points):
        if e in seen:
            continue
        orbit = {e} | {index[frozenset(map(tuple, np.round(g(p), 9)))] for g in _maps()}
        seen |= orbit
        orbits.append(orbit)
    return orbits


@pytest.mark.parametrize("n", [1, 2, 5, 8])
@pytest.mark.parametrize("kind", ["cells", "edges", "tows"])
def test_each_orbit_has_one_representative_weighted_by_its_size(n, kind):
    """Every orbit of the grid's entities under the two diagonal mirrors and the 180°
    rotation has exactly one entity with a weight, and the weight is the orbit's size
    (so the weights add up to the number of entities); checked against orbits found by
    brute-force matching."""
    points = _grid_entities(n)[kind]
    w = orbit_weights(points, _maps(), quantum=L / n / 1000)
    assert w.sum() == len(points)
    for orbit in _brute_orbits(points):
        reps = [e for e in orbit if w[e] > 0]
        assert len(reps) == 1
        assert w[reps[0]] == len(orbit)


@pytest.mark.parametrize("n", [2, 5, 8])
@pytest.mark.parametrize("kind", ["cells", "edges", "tows"])
def test_each_ranking_picks_one_representative_of_each_orbit(n, kind):
    """Ranked by the keys of their images under one of the group's maps, an orbit again
    has exactly one representative, weighted by its size; and on an orbit of four, the
    identity and the three maps pick its four entities (four different quarters)."""
    points = _grid_entities(n)[kind]
    q = L / n / 1000
    ws = [orbit_weights(points, _maps(), q, order) for order in (None, *_maps())]
    for w in ws:
        assert w.sum() == len(points)
    for orbit in _brute_orbits(points):
        reps = [[e for e in orbit if w[e] > 0] for w in ws]
        assert all(len(r) == 1 and w[r[0]] == len(orbit) for r, w in zip(reps, ws, strict=True))
        if len(orbit) == 4:
            assert {r[0] for r in reps} == orbit


def test_the_weights_do_not_depend_on_the_entity_order():
    """The representative is chosen by geometry: entities and their vertices shuffled,
    the same entities carry the same weights."""
    points = _grid_entities(6)["cells"]
    rng = np.random.default_rng(1)
    perm = rng.permutation(len(points))
    shuffled = points[perm][:, rng.permutation(4)]
    w = orbit_weights(points, _maps(), quantum=L / 6000)
    np.testing.assert_array_equal(orbit_weights(shuffled, _maps(), quantum=L / 6000), w[perm])


def test_coordinates_off_the_grid_are_refused():
    points = _grid_entities(2)["cells"] + 0.3e-3  # 0.3 quanta of 1e-3 in off
    with pytest.raises(ValueError, match=r"quanta off the 0\.001 in grid"):
        orbit_weights(points, _maps(), quantum=1e-3)


def _drape(fundamental: bool) -> Drape:
    sets = {
        "mesh.cell": "0.5",
        "medium.bending_stiffness": "3.4e-6",
        "tools.friction": "0.3",
        "solver.fundamental_domain": str(fundamental).lower(),
    }
    return Drape(load_case("drape", overrides=[f"{k}={v}" for k, v in sets.items()]))


def _reduced_system(run: Drape):
    """S Sᵀ F and S (Sᵀ J S) Sᵀ at a fixed symmetric state (0.02 in at most, the punch
    touching the pole), with the contact's and the inertia's nodal terms: Sᵀ F and
    Sᵀ J S mapped back to the full dofs, which do not depend on how the reduced unknowns
    are numbered (the quarter's reduction gives its columns to the ranks that assemble
    them, the whole blank's to the ranks owning each orbit's first node). The state is
    the projection S Sᵀ of 0.02 sin(0.7 i) at global dof i."""
    red, sys_ = run.reduction, run.system
    sys_.nodal_terms = [run.contact, run.inertia]
    x = sys_.create_vector()
    r0, r1 = x.getOwnershipRange()
    x.array[:] = 0.02 * np.sin(0.7 * np.arange(r0, r1))
    xr = red.create_vector()
    red.restrict(x, xr)
    red.expand(xr, x)
    F = x.duplicate()
    sys_.residual(None, x, F)
    Fr = red.create_vector()
    red.S.multTranspose(F, Fr)
    red.expand(Fr, F)
    sys_.jacobian(None, x, sys_.J, sys_.J)
    St = red.S.transpose(PETSc.Mat())  # a new Sᵀ (without ``out``, in place)
    return F, sys_.J.ptap(red.S).ptap(St)


def test_the_quarter_blank_assembles_the_whole_reduced_system():
    """With the symmetry eliminated, Newton's residual and Jacobian assembled on the
    quarter blank (``solver.fundamental_domain``, the default) are the whole blank's
    Sᵀ F and Sᵀ J S to the rounding, with the hinge bending (interior facets), tows,
    friction and inertia in. On the 16 × 16 cells of cell 1/2 in, the 32 cells on the
    diagonals pair up (16 orbits of 2) and the other 224 make 56 orbits of 4: 72 cells
    assembled; of the 17² nodes, the centre is alone, the 32 others on the diagonals
    pair up and the other 256 make 64 orbits of 4: 81 nodes."""
    quarter, whole = _drape(True), _drape(False)
    assert whole.domain is None
    comm = MPI.COMM_WORLD
    assert comm.allreduce(quarter.domain.counts["membrane"][0]) == 72
    assert comm.allreduce(quarter.domain.counts["membrane"][1]) == 256
    assert comm.allreduce(len(quarter.system.node_weights[0])) == 81
    assert comm.allreduce(quarter.system.node_weights[1].sum()) == 17**2
    Fq, Jq = _reduced_system(quarter)
    Fw, Jw = _reduced_system(whole)
    assert Fw.norm() > 1e-3  # a state that loads the blank
    Fq.axpy(-1.0, Fw)
    assert Fq.norm() < 1e-12 * Fw.norm()
    scale = Jw.norm()
    Jq.axpy(-1.0, Jw)
    assert Jq.norm() < 1e-12 * scale


def test_a_rank_without_representatives_adds_nothing():
    """A rank may own no node of the quarter blank (at two ranks on the thesis mesh, the
    partition can leave one rank none): its nodal terms then add nothing, and the
    step limiter's check over no node limits nothing."""
    run = _drape(True)
    u = np.zeros(run.system.u.x.array.size)
    u[2::3] = -0.01  # every node 0.01 in down: the pole into the punch's top
    none = (np.empty(0, np.int64), np.empty(0))
    F = np.zeros_like(u)
    for term in (run.contact, run.inertia):
        term.add_residual(u, F, 0.0, none)
        term.add_jacobian(u, run.system.J, 0.0, none)
    assert not F.any()
    assert run.contact.step_scale(u, -u, 0.0, 1e-4, nodes=none[0]) == 1.0
    assert run.contact.step_scale(u, np.full_like(u, -1.0), 0.0, 1e-4) < 1.0


def test_a_rank_s_share_of_the_entities_gets_the_whole_set_s_weights():
    """A rank computes the weights of its own entities only, whose images may lie
    outside them: the weights of any subset are the whole set's weights there (here the
    25 cells of [0, 2.5]², whose images reach 4 in, and among them two on the
    antidiagonal that its mirror maps onto themselves)."""
    points = _grid_entities(8)["cells"]
    w = orbit_weights(points, _maps(), quantum=L / 8000)
    corner = np.flatnonzero(points.max(axis=(1, 2)) <= 2.5)
    assert len(corner) == 25
    sub = orbit_weights(points[corner], _maps(), quantum=L / 8000)
    np.testing.assert_array_equal(sub, w[corner])


def test_the_ranks_share_the_quarter_and_own_its_unknowns():
    """The quarter of the blank that the ranks share the most evenly is assembled
    (serially the first, ranked by x): its largest count of representative shells on a
    rank is the least of the four quarters' (counted here from the owned shells' plan
    coordinates). At two ranks on cell 1/2 in, the first quarter (x ≤ 4 in, between the
    diagonals) lies on one rank when the partition cuts the blank at x = 4 in; before the
    choice, the other rank assembled nothing; now no rank holds more than 60 % of the
    72. (At three ranks one of the four quarters is the best there is, but a rank may
    still hold none: 0, 26 and 46 shells, measured.) Each representative node's reduced
    unknowns belong to the rank that assembles it."""
    run = _drape(True)
    comm = MPI.COMM_WORLD
    counts = comm.allgather(run.domain.counts["membrane"][0])
    assert sum(counts) == 72
    mesh = run.preform.membrane
    owned = mesh.topology.index_map(2).size_local
    plan = mesh.geometry.x[compat.geometry_dofmap(mesh)[:owned]][..., :2]
    maps = run._symmetry_maps()
    quarters = [
        max(comm.allgather(int((orbit_weights(plan, maps, 0.5e-3, g) > 0).sum())))
        for g in (None, *maps)
    ]
    assert max(counts) == min(quarters) == quarters[run.domain.order], (counts, quarters)
    if comm.size == 1:
        assert run.domain.order == 0
    if comm.size == 2:
        assert max(counts) <= 0.6 * 72, counts
    S = run.reduction.S
    c0, c1 = S.getOwnershipRangeColumn()
    r0 = S.getOwnershipRange()[0]
    nodes, _ = run.system.node_weights
    for n in nodes:
        for i in range(3):
            cols, _ = S.getRow(r0 + 3 * int(n) + i)
            assert all(c0 <= c < c1 for c in cols), (n, cols, c0, c1)


def test_the_candidate_whose_largest_share_is_least_is_chosen():
    """Counts per rank (rows) and candidate (columns), worked by hand: the candidate
    whose largest count is the least, and the first of them on a tie."""
    assert least_largest([[72, 36, 0, 36], [0, 36, 72, 36]]) == 1  # 72, 36, 72, 36
    assert least_largest([[10, 20], [30, 20], [5, 25]]) == 1  # 30 against 25
    assert least_largest([[3, 3, 3]]) == 0
    assert least_largest([[0, 46, 40, 26], [26, 26, 16, 46], [46, 0, 16, 0]]) == 2  # 46, 46, 40, 46
