"""gmsh model and .msh files of the checkerboard."""

import gmsh
import numpy as np
import pytest

from dolfinx_preform import tags
from dolfinx_preform.geometry import (
    CheckerboardSpec,
    checkerboard_arrays,
    checkerboard_model,
    gmsh_session,
    write_checkerboard_msh,
)
from dolfinx_preform.mesh import read_gmsh_arrays

from ..conftest import serial_only

pytestmark = serial_only()


def test_physical_groups_and_counts(tmp_path):
    spec = CheckerboardSpec(16.0, 8.0, 1 / 6)
    path = tmp_path / "b.msh"
    write_checkerboard_msh(spec, path)
    with gmsh_session():
        gmsh.open(str(path))
        data = read_gmsh_arrays(gmsh.model)
        gmsh.model.remove()
    names = set(data.physical_groups)
    assert names == {
        "shells",
        "nodes_without_tow",
        *tags.TOW_NAMES.values(),
        *tags.EDGE_NAMES.values(),
    }
    assert len(data.quads) == 4608
    assert len(data.lines) == 4608
    assert np.bincount(data.line_tags).tolist() == [0, 2304, 2304]
    assert sorted(np.bincount(data.edge_tags)[3:].tolist()) == [48, 48, 96, 96]
    cb = checkerboard_arrays(spec)
    # ASCII MSH stores 16 significant digits: 1/6-multiples come back within an ulp or two.
    np.testing.assert_allclose(data.x, cb.nodes, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(data.quads, cb.quads[np.argsort(cb.quad_kind, kind="stable")])


def test_in_memory_model_matches_file(tmp_path):
    spec = CheckerboardSpec(2.0, 1.0, 0.25)
    with gmsh_session():
        checkerboard_model(spec)
        a = read_gmsh_arrays(gmsh.model)
        gmsh.model.remove()
    write_checkerboard_msh(spec, tmp_path / "c.msh")
    with gmsh_session():
        gmsh.open(str(tmp_path / "c.msh"))
        b = read_gmsh_arrays(gmsh.model)
        gmsh.model.remove()
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-14)
    for name in ("quads", "quad_tags", "lines", "line_tags", "edges", "edge_tags"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_written_twice_is_the_same_file(tmp_path):
    spec = CheckerboardSpec(8.0, 8.0, 1 / 6)
    write_checkerboard_msh(spec, tmp_path / "a.msh")
    write_checkerboard_msh(spec, tmp_path / "b.msh")
    assert (tmp_path / "a.msh").read_bytes() == (tmp_path / "b.msh").read_bytes()


def test_failed_write_leaves_no_file(tmp_path, monkeypatch):
    def boom(_name):
        raise RuntimeError("disk full")

    monkeypatch.setattr(gmsh, "write", boom)
    with pytest.raises(RuntimeError):
        write_checkerboard_msh(CheckerboardSpec(2.0, 1.0, 0.5), tmp_path / "x.msh")
    assert list(tmp_path.iterdir()) == []
