"""The committed thesis meshes in meshes/ regenerate bit for bit."""

import pytest

from dolfinx_preform.cli import THESIS_MESHES, main

from ..conftest import REPO, serial_only


@serial_only()
@pytest.mark.parametrize("name", sorted(THESIS_MESHES))
def test_thesis_mesh_regenerates_bit_for_bit(tmp_path, name, capsys):
    assert main(["mesh", "thesis", "--out-dir", str(tmp_path)]) == 0
    committed = REPO / "meshes" / name
    assert committed.is_file(), f"{committed} missing: run `preform mesh thesis`"
    assert (tmp_path / name).read_bytes() == committed.read_bytes()
