"""Loading a preform into DOLFINx: two meshes over one node set (serial and MPI)."""

import os

import numpy as np
import pytest

from dolfinx_preform import compat, tags
from dolfinx_preform.exceptions import InputError
from dolfinx_preform.mesh import SCOTCH_THREADS, load_preform


def _global_count(comm, local):
    return comm.allreduce(int(local))


@pytest.mark.parametrize(
    ("length", "width", "expected"),
    # thesis counts (BRIEF §2): 4608 + 4608 for 16 × 8 in, 2304 + 2304 for 8 × 8 in;
    # nodes (nx+1)(ny+1), two corners on no tow.
    [(16.0, 8.0, (4608, 4608, 97 * 49)), (8.0, 8.0, (2304, 2304, 49 * 49))],
)
def test_thesis_meshes_load_with_exact_counts(msh_file, comm, length, width, expected):
    pm = load_preform(msh_file(length, width, 1 / 6), comm)
    c = pm.counts()
    assert (c["shells"], c["trusses"], c["membrane_nodes"]) == expected
    assert c["tow_nodes"] == expected[2] - 2
    assert pm.membrane.geometry.dim == 3 and pm.tows.geometry.dim == 3
    assert pm.membrane.topology.dim == 2 and pm.tows.topology.dim == 1


def test_tags(msh_file, comm):
    pm = load_preform(msh_file(4.0, 2.0, 0.25), comm)  # 16 × 8 cells
    nc = {k: _global_count(comm, (pm.membrane_cells.values == k).sum()) for k in (1, 2)}
    assert nc == {tags.CROSSING_SHELL: 64, tags.PLAIN_SHELL: 64}
    # facets: count owned ones only (shared facets appear on two ranks without ghosts)
    fmap = pm.membrane.topology.index_map(1)
    owned = pm.membrane_facets.indices < fmap.size_local
    counts = {
        t: _global_count(comm, (pm.membrane_facets.values[owned] == t).sum())
        for t in tags.EDGE_NAMES
    }
    assert counts == {
        tags.CLAMP_LEFT: 8,
        tags.CLAMP_RIGHT: 8,
        tags.FREE_BOTTOM: 16,
        tags.FREE_TOP: 16,
    }
    for t, axis, value in [
        (tags.CLAMP_LEFT, 0, 0.0),
        (tags.CLAMP_RIGHT, 0, 4.0),
        (tags.FREE_BOTTOM, 1, 0.0),
        (tags.FREE_TOP, 1, 2.0),
    ]:
        for f in pm.membrane_facets.find(t):
            xs = dolfinx_entity_x(pm.membrane, 1, f)
            assert np.allclose(xs[:, axis], value), (t, xs)
    tc = {k: _global_count(comm, (pm.tow_cells.values == k).sum()) for k in (1, 2)}
    assert tc == {tags.TOW_PLUS: 64, tags.TOW_MINUS: 64}


def dolfinx_entity_x(mesh, dim, entity):
    import dolfinx.mesh

    nodes = dolfinx.mesh.entities_to_geometry(mesh, dim, np.array([entity], np.int32))
    return mesh.geometry.x[nodes[0]]


def test_tow_cells_are_quad_diagonals_of_their_family(msh_file, comm):
    pm = load_preform(msh_file(2.0, 1.0, 0.25), comm)
    x = pm.tows.geometry.x
    cells = compat.geometry_dofmap(pm.tows)
    d = x[cells[:, 1]] - x[cells[:, 0]]
    d *= np.sign(d[:, :1])  # orient along +x
    fam = np.empty(len(cells), np.int32)
    fam[pm.tow_cells.indices] = pm.tow_cells.values
    np.testing.assert_allclose(np.abs(d[:, 0]), 0.25)
    np.testing.assert_allclose(d[fam == tags.TOW_PLUS, 1], 0.25)
    np.testing.assert_allclose(d[fam == tags.TOW_MINUS, 1], -0.25)


def test_shared_node_set(msh_file, comm):
    """Same input index -> same coordinates in both meshes."""
    pm = load_preform(msh_file(3.0, 1.5, 0.25), comm)
    gm, gt = pm.membrane.geometry, pm.tows.geometry
    pairs_m = comm.allgather(
        dict(zip(gm.input_global_indices.tolist(), map(tuple, gm.x), strict=True))
    )
    pairs_t = comm.allgather(
        dict(zip(gt.input_global_indices.tolist(), map(tuple, gt.x), strict=True))
    )
    m = {k: v for d in pairs_m for k, v in d.items()}
    t = {k: v for d in pairs_t for k, v in d.items()}
    assert set(t) <= set(m)
    assert len(m) - len(t) == 2  # the two corners on no tow
    assert all(t[k] == m[k] for k in t)


def test_the_partition_is_the_same_on_every_build(msh_file, comm, monkeypatch):
    """PT-SCOTCH partitions with one thread (the variable set unless the user set it),
    and then every build of one preform gives each rank the same cells in the same order.
    With threads, Debian's DOLFINx 0.9 at two ranks swapped the ranks' halves in 14 of
    240 builds of the reduced drape's blank (measured); this test's 32 builds of that
    blank, with the variable left unset, failed 4 of 8 runs there (measured)."""
    monkeypatch.delenv(SCOTCH_THREADS, raising=False)
    path = msh_file(8.0, 8.0, 0.5)  # the reduced drape's blank
    cells = []
    for ghosts in [True, False] * 16:
        pm = load_preform(path, comm, ghost_facets=ghosts)
        assert os.environ[SCOTCH_THREADS] == "1"
        m = pm.membrane
        cells.append((ghosts, m.topology.original_cell_index.copy(), m.geometry.x.copy()))
    for ghosts, c, x in cells[2:]:
        c0, x0 = cells[0 if ghosts else 1][1:]
        np.testing.assert_array_equal(c, c0)
        np.testing.assert_array_equal(x, x0)
    monkeypatch.setenv(SCOTCH_THREADS, "2")  # the user's choice is kept
    load_preform(path, comm)
    assert os.environ[SCOTCH_THREADS] == "2"


def test_missing_file(comm, shared_tmp):
    with pytest.raises(InputError) as e:
        load_preform(shared_tmp / "nope.msh", comm)
    assert e.value.field == "mesh"


def test_garbage_file(comm, shared_tmp):
    bad = shared_tmp / "bad.msh"
    if comm.rank == 0:
        bad.write_text("this is not a mesh\n")
    comm.barrier()
    with pytest.raises(InputError) as e:
        load_preform(bad, comm)
    assert e.value.field == "mesh"
