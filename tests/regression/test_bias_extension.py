"""The bias-extension case: the physics checks of issue 3 on reduced meshes (CI), the
thesis mesh under ``-m slow``, and serial == parallel."""

import json

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.cases.bias_extension import BiasExtension
from dolfinx_preform.cases.runner import run_case
from dolfinx_preform.config import load_case
from dolfinx_preform.post.theory import pin_jointed_half_angle
from dolfinx_preform.results import read_history


def _case(**sets):
    return load_case("bias-extension", overrides=[f"{k}={v}" for k, v in sets.items()])


@pytest.fixture(scope="module")
def reduced_run(tmp_path_factory):
    """The thesis set-up at cell 1/3 in (1152 + 1152 elements), to its kinematic limit."""
    comm = MPI.COMM_WORLD
    path = tmp_path_factory.mktemp("bias") if comm.rank == 0 else None
    path = comm.bcast(str(path), root=0)
    outcome, run_dir = run_case(_case(**{"mesh.cell": "0.3333333333333333"}), f"{path}/run", comm)
    return outcome, run_dir


def test_runs_validly_to_its_kinematic_limit(reduced_run):
    outcome, _ = reduced_run
    # Measured (cell 1/3): the zone-junction quads at (4, 4) and (12, 4) turn non-convex
    # at 21.4 % elongation; the thesis mesh (cell 1/6) stops at 19.3 %.
    assert outcome.status == "limit"
    assert "non-convex" in outcome.reason
    assert 0.19 < outcome.final_elongation < 0.25
    assert all(r["min_jacobian"] > 0 for r in outcome.history)  # every quad convex
    assert all(r["min_qp_jacobian"] >= 0.01 for r in outcome.history)
    assert all(r["newton_iterations"] <= 30 for r in outcome.history)
    # the cut-back attempts are counted under their reasons; the limit's own is one
    assert sum(outcome.rejections.values()) == outcome.attempts - outcome.steps
    assert any("non-convex" in k for k in outcome.rejections)


def test_center_angle_follows_pin_jointed_theory_then_jams(reduced_run):
    outcome, _ = reduced_run
    e = np.array([r["elongation"] for r in outcome.history])
    a = np.array([r["center_half_angle"] for r in outcome.history])
    early = e <= 0.10 + 1e-12
    theory = pin_jointed_half_angle(e[early], 16.0, 8.0)
    # issue 3: within 1° of the pin-jointed theory up to 10 % (measured at cell 1/3:
    # 0.75° at 10 %, where the jamming stage-1 modulus already resists scissoring)
    assert np.abs(a[early] - theory).max() < 1.0
    # after jamming it levels off in the thesis' 15-20° band while sliding carries on
    late = e >= outcome.final_elongation - 0.01
    assert 15.0 <= a[-1] <= 20.0
    assert np.ptp(a[late]) < 1.0
    assert outcome.history[-1]["max_stage"] == 3.0
    assert outcome.history[-1]["max_sliding"] > outcome.history[0]["max_sliding"]


def test_run_directory(reduced_run):
    outcome, run_dir = reduced_run
    if MPI.COMM_WORLD.rank != 0:
        return
    hist = read_history(run_dir / "history.csv")
    assert len(hist["step"]) == outcome.steps
    np.testing.assert_array_equal(hist["force"], [r["force"] for r in outcome.history])
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "limit" and summary["steps"] == outcome.steps
    assert summary["units"]["force"] == "lbf"
    for png in ("force.png", "center_angle.png", "deformed.png", "stages.png"):
        assert (run_dir / png).read_bytes()[:4] == b"\x89PNG"
    assert (run_dir / "fields" / "displacement.bp").is_dir()
    assert (run_dir / "fields" / "cells.bp").is_dir()


def test_force_grows_and_stiffens(reduced_run):
    outcome, _ = reduced_run
    f = np.array([r["force"] for r in outcome.history])
    assert np.all(np.diff(f) > 0)
    # jamming stiffens the response: force at the limit many times that at 10 %
    e = np.array([r["elongation"] for r in outcome.history])
    assert f[-1] > 10 * f[np.argmin(np.abs(e - 0.10))]


def test_serial_and_parallel_histories_agree():
    """The same history on COMM_SELF and on COMM_WORLD (1e-8 relative)."""
    sets = {"mesh.cell": "0.6666666666666666", "loading.max_elongation": 0.12}
    runs = {}
    for name, comm in (("self", MPI.COMM_SELF), ("world", MPI.COMM_WORLD)):
        runs[name] = BiasExtension(_case(**sets), comm).run()
    a, b = runs["self"], runs["world"]
    assert a.status == b.status == "completed"
    assert a.steps == b.steps
    for col in ("force", "center_half_angle", "min_jacobian", "max_sliding"):
        x = np.array([r[col] for r in a.history])
        y = np.array([r[col] for r in b.history])
        np.testing.assert_allclose(y, x, rtol=1e-8, atol=1e-12, err_msg=col)
    assert [r["newton_iterations"] for r in a.history] == [
        r["newton_iterations"] for r in b.history
    ]


@pytest.mark.slow
def test_thesis_mesh(tmp_path_factory):
    """The full thesis case (4608 + 4608): ``pytest -m slow``. Measured: limit at 19.3 %."""
    comm = MPI.COMM_WORLD
    path = tmp_path_factory.mktemp("thesis") if comm.rank == 0 else None
    path = comm.bcast(str(path), root=0)
    outcome, _ = run_case(_case(), f"{path}/run", comm)
    assert outcome.status == "limit"
    assert 0.18 < outcome.final_elongation < 0.25
    e = np.array([r["elongation"] for r in outcome.history])
    a = np.array([r["center_half_angle"] for r in outcome.history])
    early = e <= 0.10 + 1e-12
    assert np.abs(a[early] - pin_jointed_half_angle(e[early], 16.0, 8.0)).max() < 1.0
    assert 15.0 <= a[-1] <= 20.0
