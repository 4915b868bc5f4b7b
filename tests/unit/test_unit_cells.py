"""The thesis' earlier unit cells (rack-edge pinned, tongue and groove): counts, tags,
shared nodes, bad inputs, and the gmsh → DOLFINx round trip (serial and MPI)."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform import tags
from dolfinx_preform.exceptions import InputError
from dolfinx_preform.geometry.unit_cells import (
    RackEdgeSpec,
    TongueGrooveSpec,
    rack_edge_arrays,
    tongue_groove_arrays,
    write_unit_cell_msh,
)
from dolfinx_preform.mesh import load_preform


def _no_duplicate_nodes(nodes):
    keys = np.round(nodes / 1e-9).astype(np.int64)
    assert len(np.unique(keys, axis=0)) == len(nodes)


def _families_of_node(uc):
    fam = {}
    for (a, b), f in zip(uc.tows, uc.tow_family, strict=True):
        for n in (int(a), int(b)):
            fam.setdefault(n, set()).add(int(f))
    return fam


# -- rack-edge pinned -------------------------------------------------------------------


def test_rack_edge_thesis_specimen():
    spec = RackEdgeSpec.from_counts(8.0, 4.0, 31, 13)
    # tan θ0 = (W / ny) / (L / nx) = 31 · 4 / (13 · 8)
    assert spec.fiber_angle == pytest.approx(math.degrees(math.atan(124 / 104)))
    assert 49.9 < spec.fiber_angle < 50.1
    uc = rack_edge_arrays(spec)
    # rhombus centres (a, b), 1 <= a <= 61, 1 <= b <= 25, a + b odd:
    # 31 odd a × 12 even b + 30 even a × 13 odd b = 762
    assert len(uc.quads) == 762
    _no_duplicate_nodes(uc.nodes)
    assert np.all(uc.quad_kind == tags.CROSSING_SHELL)


@pytest.mark.parametrize(("nx", "ny"), [(31, 13), (12, 5), (2, 1), (1, 2), (3, 2)])
def test_rack_edge_tows_are_the_rhombus_sides_pinned(nx, ny):
    uc = rack_edge_arrays(RackEdgeSpec.from_counts(2.0 * nx, 1.5 * ny, nx, ny))
    sides = np.sort(np.concatenate([uc.quads[:, [k, (k + 1) % 4]] for k in range(4)]), axis=1)
    # every rhombus side is one tow segment and every tow segment a rhombus side
    assert {tuple(e) for e in sides} == {tuple(e) for e in np.sort(uc.tows, axis=1)}
    assert len(np.unique(np.sort(uc.tows, axis=1), axis=0)) == len(uc.tows)
    # the tows make ±θ0 with x, each segment ordered along +x
    d = uc.nodes[uc.tows[:, 1]] - uc.nodes[uc.tows[:, 0]]
    ang = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    theta = uc.spec.fiber_angle
    np.testing.assert_allclose(ang[uc.tow_family == tags.TOW_PLUS], theta, atol=1e-9)
    np.testing.assert_allclose(ang[uc.tow_family == tags.TOW_MINUS], -theta, atol=1e-9)
    # pinned: every node lies on a tow of each family
    fam = _families_of_node(uc)
    assert set(fam) == set(range(len(uc.nodes)))
    assert all(v == {tags.TOW_PLUS, tags.TOW_MINUS} for v in fam.values())
    np.testing.assert_array_equal(uc.pinned_nodes, np.arange(len(uc.nodes)))
    # segments of one tow lie on one line: b − a (+) or a + b (−) constant per tow id
    for f in (tags.TOW_PLUS, tags.TOW_MINUS):
        sel = uc.tow_family == f
        p0 = uc.nodes[uc.tows[sel, 0], :2]
        s = math.tan(math.radians(theta)) * (1 if f == tags.TOW_PLUS else -1)
        offset = p0[:, 1] - s * p0[:, 0]
        for tid in np.unique(uc.tow_id[sel]):
            assert np.ptp(offset[uc.tow_id[sel] == tid]) < 1e-9


def test_rack_edge_clamps_grip_the_end_teeth():
    spec = RackEdgeSpec.from_counts(8.0, 4.0, 12, 5)
    uc = rack_edge_arrays(spec)
    left = np.unique(uc.edges[tags.CLAMP_LEFT])
    right = np.unique(uc.edges[tags.CLAMP_RIGHT])
    np.testing.assert_allclose(np.sort(np.unique(uc.nodes[left, 0])), [0.0, spec.hx / 2])
    np.testing.assert_allclose(
        np.sort(np.unique(uc.nodes[right, 0])), [8.0 - spec.hx / 2, 8.0], rtol=1e-12
    )
    # the 2 ny − 1 left nodes (ny − 1 at x = 0, ny at x = hx/2) are joined by 2 ny − 2 edges
    assert len(left) == 2 * spec.ny - 1 and len(uc.edges[tags.CLAMP_LEFT]) == 2 * spec.ny - 2
    bottom = uc.nodes[np.unique(uc.edges[tags.FREE_BOTTOM]), 1]
    np.testing.assert_allclose(np.unique(bottom), [0.0, spec.hy / 2], atol=1e-12)
    # every boundary edge is tagged exactly once
    tagged = np.concatenate(list(uc.edges.values()))
    assert len(np.unique(np.sort(tagged, axis=1), axis=0)) == len(tagged)


# -- tongue and groove ------------------------------------------------------------------


def test_tongue_groove_thesis_counts():
    uc = tongue_groove_arrays(TongueGrooveSpec(16.0, 8.0, 1.0 / 3.0))
    # 48 × 24 quads; thesis §3.4.2: "1223 truss elements and 1153 shell elements". The
    # 1223 is not put in: it comes out of the construction (1081 full segments + 142
    # trimmed at the edges), see the module docstring.
    assert len(uc.quads) == 1152
    assert len(uc.tows) == 1223
    length = np.linalg.norm(uc.nodes[uc.tows[:, 1]] - uc.nodes[uc.tows[:, 0]], axis=1)
    diagonal = math.sqrt(2.0) / 3.0
    assert np.count_nonzero(np.isclose(length, 2 * diagonal)) == 1081
    assert np.count_nonzero(np.isclose(length, diagonal)) == 142


@pytest.mark.parametrize(("nx", "ny"), [(48, 24), (6, 4), (2, 2), (5, 3), (3, 7)])
def test_tongue_groove_structure(nx, ny):
    spec = TongueGrooveSpec(0.5 * nx, 0.5 * ny, 0.5)
    uc = tongue_groove_arrays(spec)
    _no_duplicate_nodes(uc.nodes)
    assert len(uc.quads) == nx * ny
    h = 0.5
    d = uc.nodes[uc.tows[:, 1]] - uc.nodes[uc.tows[:, 0]]
    n = np.rint(np.abs(d[:, 0]) / h).astype(int)
    assert set(n.tolist()) <= {1, 2}  # one or two diagonals long
    sign = np.where(uc.tow_family == tags.TOW_PLUS, 1.0, -1.0)
    np.testing.assert_allclose(d[:, 1], sign * d[:, 0], atol=1e-12)  # ±45°, along +x
    # every quad diagonal is covered by exactly one tow segment
    covered = {}
    for (a, _), di, f in zip(uc.tows, d, uc.tow_family, strict=True):
        x0 = uc.nodes[a, :2]
        for k in range(round(abs(di[0]) / h)):
            p = x0 + (k + 0.5) * di[:2] / round(abs(di[0]) / h)
            key = (round(p[0] / h - 0.5), round(p[1] / h - 0.5), int(f))
            covered[key] = covered.get(key, 0) + 1
    assert len(covered) == 2 * nx * ny and set(covered.values()) == {1}
    # a full segment passes over the node in its middle without being attached to it;
    # that node belongs to a tow of the other family
    fam = _families_of_node(uc)
    full = n == 2
    mid = 0.5 * (uc.nodes[uc.tows[full, 0]] + uc.nodes[uc.tows[full, 1]])
    mid_idx = np.rint(mid[:, 1] / h).astype(int) * (nx + 1) + np.rint(mid[:, 0] / h).astype(int)
    for m, f in zip(mid_idx, uc.tow_family[full], strict=True):
        assert int(f) not in fam[int(m)]
    # every node is on a tow; two families share a node only on the specimen's edge
    assert set(fam) == set(range(len(uc.nodes)))
    p = uc.nodes[uc.pinned_nodes]
    on_edge = (p[:, 0] < 1e-12) | (p[:, 0] > spec.length - 1e-12)
    on_edge |= (p[:, 1] < 1e-12) | (p[:, 1] > spec.width - 1e-12)
    assert np.all(on_edge)
    assert len(uc.nodes_without_tow) == 0


def test_tongue_groove_edges():
    uc = tongue_groove_arrays(TongueGrooveSpec(4.0, 2.0, 0.5))
    x, y = uc.nodes[:, 0], uc.nodes[:, 1]
    assert np.all(x[uc.edges[tags.CLAMP_LEFT]] == 0.0)
    assert np.all(x[uc.edges[tags.CLAMP_RIGHT]] == 4.0)
    assert np.all(y[uc.edges[tags.FREE_BOTTOM]] == 0.0)
    assert np.all(y[uc.edges[tags.FREE_TOP]] == 2.0)
    assert [len(uc.edges[t]) for t in tags.EDGE_NAMES] == [4, 4, 8, 8]


# -- bad inputs -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: RackEdgeSpec(8.0, 4.0, 0.3, 50.0), "cell"),  # 8 / 0.3 not whole
        (lambda: RackEdgeSpec(8.0, 4.0, 0.25, 50.0), "cell"),  # width not whole rows
        (lambda: RackEdgeSpec(-8.0, 4.0, 0.25, 45.0), "length"),
        (lambda: RackEdgeSpec(8.0, 0.0, 0.25, 45.0), "width"),
        (lambda: RackEdgeSpec(8.0, 4.0, 0.0, 45.0), "cell"),
        (lambda: RackEdgeSpec(8.0, 4.0, 0.25, 90.0), "fiber_angle"),
        (lambda: RackEdgeSpec(8.0, 4.0, 0.25, -5.0), "fiber_angle"),
        (lambda: RackEdgeSpec(8.0, 4.0, 0.25, float("nan")), "fiber_angle"),
        (lambda: RackEdgeSpec.from_counts(8.0, 4.0, 0, 13), "nx"),
        (lambda: RackEdgeSpec.from_counts(8.0, 4.0, 1, 1), "cell"),  # no whole rhombus
        (lambda: RackEdgeSpec.from_counts(8.0, 4.0, 31, 2.5), "ny"),
        (lambda: RackEdgeSpec.from_counts(8.0, -4.0, 31, 13), "width"),
        (lambda: TongueGrooveSpec(16.0, 8.0, 0.3), "cell"),
        (lambda: TongueGrooveSpec(1.0, 1.0, 1.0), "cell"),  # one cell: no unit cell fits
        (lambda: TongueGrooveSpec(16.0, 8.0, -1 / 3), "cell"),
        (lambda: TongueGrooveSpec(16.0, 8.0, 1 / 3, 0.0), "fiber_angle"),
        (lambda: TongueGrooveSpec(float("inf"), 8.0, 1 / 3), "length"),
    ],
)
def test_bad_inputs_name_the_field(make, field):
    with pytest.raises(InputError) as err:
        make()
    assert err.value.field == field
    assert "must" in err.value.message


# -- into DOLFINx ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "spec",
    [RackEdgeSpec.from_counts(8.0, 4.0, 12, 5), TongueGrooveSpec(4.0, 2.0, 1.0 / 3.0)],
    ids=["rack-edge", "tongue-groove"],
)
def test_msh_round_trip_into_dolfinx(spec, shared_tmp):
    comm = MPI.COMM_WORLD
    path = shared_tmp / "uc.msh"
    uc = write_unit_cell_msh(spec, path, comm=comm)
    counts = comm.bcast(
        (len(uc.quads), len(uc.tows), len(uc.nodes)) if comm.rank == 0 else None, root=0
    )
    pm = load_preform(path, comm)
    c = pm.counts()
    assert (c["shells"], c["trusses"], c["membrane_nodes"]) == counts
    if comm.size == 1:
        assert c["tow_nodes"] == counts[2]
    else:
        # DOLFINx assumes at most two cells per facet; at a pinned node four tow segments
        # meet (a non-manifold vertex of the interval mesh), and such a node may be
        # given a copy on each rank. Harmless: every tow dof is slaved to its membrane
        # node through P (u_t = P u_s, F += Pᵀ F_t), so copies add up correctly; the
        # study's serial == parallel test checks the answers.
        assert c["tow_nodes"] >= counts[2]
    for tag in tags.EDGE_NAMES:
        n = comm.allreduce(len(pm.membrane_facets.find(tag)))
        assert n > 0
    fam = pm.tow_cells.values[pm.tow_cells.indices < pm.tows.topology.index_map(1).size_local]
    assert comm.allreduce(int(np.count_nonzero(fam == tags.TOW_PLUS))) > 0
    assert comm.allreduce(int(np.count_nonzero(fam == tags.TOW_MINUS))) > 0


# -- in the coupled system ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "law"),
    [
        (RackEdgeSpec.from_counts(2.0, 1.0, 4, 2), "mooney-rivlin"),
        (TongueGrooveSpec(2.0, 1.0, 0.25), "transition-medium"),
    ],
    ids=["rack-edge+mooney-rivlin", "tongue-groove+transition-medium"],
)
def test_coupled_jacobian_is_the_derivative_of_the_residual(spec, law):
    """Taylor test on the unit-cell systems (exact tow tangent): second order, so the
    tongue-and-groove segments' couplings between nodes that share no quad are in J."""
    from dolfinx_preform.api import build_case
    from dolfinx_preform.cases.unit_cell_study import UnitCellBiasExtension

    from ..conftest import taylor_rates

    comm = MPI.COMM_WORLD
    case = build_case("bias-extension", {"solver.mip": False})
    system = UnitCellBiasExtension(case, spec, law, comm).system
    system.set_dirichlet([])
    x = system.u.x.petsc_vec.duplicate()
    n = system.Vs.dofmap.index_map.size_local
    X = system.Vs.tabulate_dof_coordinates()[:n]
    x.array[:] = np.stack(
        [0.15 * X[:, 0] + 0.05 * np.sin(3 * X[:, 1]), -0.3 * X[:, 1] + 0.04 * X[:, 0] ** 2,
         0.02 * np.sin(X[:, 0]) * X[:, 1]],
        axis=1,
    ).ravel()  # fmt: skip
    d = x.duplicate()
    d.array[:] = np.random.default_rng(comm.rank).standard_normal(d.array.size) * 1e-3
    rem, rates = taylor_rates(system, x, d)
    assert min(rates) > 1.95, (rem, rates)
