"""The Python API: build a case, run it, read its history, fields and final state."""

import numpy as np
import pytest

import dolfinx_preform as dp
from dolfinx_preform.api import Run, setting
from dolfinx_preform.config import load_case
from dolfinx_preform.exceptions import InputError

SMALL = {"mesh.cell": "2/3", "loading.max_elongation": 0.05}


def test_setting_spells_values_as_toml():
    assert setting("medium.E1", 12.0) == "medium.E1=12.0"
    assert setting("mesh.cell", "1/3") == "mesh.cell=1/3"
    assert setting("output.field_format", "xdmf") == 'output.field_format="xdmf"'
    assert setting("loading.output_levels", np.array([0.1, 0.2])) == (
        "loading.output_levels=[0.1, 0.2]"
    )
    assert setting("output.fields", np.bool_(False)) == "output.fields=false"
    with pytest.raises(InputError, match=r"medium\.E1"):
        setting("medium.E1", object())


def test_build_case_from_code_and_file(shared_tmp, comm):
    case = dp.build_case("bias-extension", {"medium.E1": 12, "mesh.cell": "1/3"})
    assert case.medium.E1 == 12.0 and case.mesh.cell == 1 / 3
    assert dp.build_case() == load_case("bias-extension")
    path = shared_tmp / "c.toml"
    if comm.rank == 0:
        path.write_text('case = "bias-extension"\n[mesh]\ncell = 0.5\n')
    comm.barrier()
    case = dp.case_from_file(path, {"medium.G": 50.0})
    assert (case.mesh.cell, case.medium.G, case.medium.E1) == (0.5, 50.0, 10.0)
    with pytest.raises(InputError, match=r"^medium\.E9: unknown key"):
        dp.build_case("bias-extension", {"medium.E9": 1.0})


def test_run_and_read_back(shared_tmp, comm):
    case = dp.build_case("bias-extension", SMALL)
    run = dp.run(case, shared_tmp / "run", comm)
    assert run.status == "completed" and isinstance(run, Run)
    h = run.history
    assert h["elongation"][-1] == pytest.approx(0.05)
    assert len(run.records) == run.summary["steps"] == len(h["force"])
    assert run.records[-1]["force"] == h["force"][-1]
    assert set(run.fields) == {"displacement", "cells"}
    assert all(p.exists() for p in run.fields.values())
    assert run.case == case
    # the final state meets the boundary conditions: clamps at ±d/2, nothing out of plane
    state = run.final_state
    x, u = state["nodes"], run.final_displacement
    assert x.shape == u.shape == (25 * 13, 3)  # (16/(2/3) + 1) × (8/(2/3) + 1) nodes
    d = run.summary["final_displacement"]
    assert d == pytest.approx(0.05 * 16.0)
    assert np.allclose(u[np.isclose(x[:, 0], 0.0), 0], -d / 2, rtol=0, atol=1e-12)
    assert np.allclose(u[np.isclose(x[:, 0], 16.0), 0], d / 2, rtol=0, atol=1e-12)
    assert np.all(u[:, 2] == 0.0)
    assert state["quads"].shape == (24 * 12, 4)
    # the centre crossings' mean half angle is the history's last centre angle's neighbour
    angles = state["half_fiber_angle"]
    assert np.nanmin(angles) < h["center_half_angle"][-1] + 1.0 < np.nanmax(angles) + 1.0
    again = Run.load(shared_tmp / "run")
    assert np.array_equal(again.history["force"], h["force"])


def test_run_load_refuses_a_non_run(shared_tmp):
    with pytest.raises(InputError, match=r"^run_dir: .*no history\.csv"):
        Run(shared_tmp)
