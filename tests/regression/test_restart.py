"""Checkpoints and ``preform run --restart``: a stopped run goes on to the same history.

The reduced bias case (cell 2/3 in: 288 shells) to 20 % elongation, a checkpoint every 3
steps, stopped after step 8 (rows 7 and 8 are past the last checkpoint, at step 6, and
are computed again). Serially the restarted history equals the uninterrupted one bit for
bit; under ``mpiexec -n 2`` to 1e-10 relative with an absolute floor of 1e-10 lbf on the
force: two uninterrupted runs of the same case on two ranks already differ that much
(MUMPS on two ranks is not bitwise reproducible; measured 4e-12 lbf on a 0.017 lbf
force, 2.5e-10 relative, in rows before any restart), ten times below the Newton
residual tolerance solver.atol = 1e-9 lbf.
"""

import json

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.cases.runner import run_case
from dolfinx_preform.checkpoint import CHECKPOINT_DIR
from dolfinx_preform.cli import main
from dolfinx_preform.config import load_case
from dolfinx_preform.results import read_history

from .restart_support import Stop, one_line_exit_2, stop_when

SETS = [
    "mesh.cell=2/3",
    "loading.max_elongation=0.2",
    "output.checkpoint_every=3",
    "output.plots=false",
]
STOP_AFTER = 8


def _compare(full, restarted, comm):
    assert set(full) == set(restarted)
    assert len(full["step"]) == len(restarted["step"])
    for col in full:
        if col == "wall_time":  # seconds: not reproducible
            continue
        if comm.size == 1:
            np.testing.assert_array_equal(restarted[col], full[col], err_msg=col)
        else:
            atol = 1e-10 if col == "force" else 0.0  # lbf: see the module docstring
            np.testing.assert_allclose(
                restarted[col], full[col], rtol=1e-10, atol=atol, err_msg=col
            )


def _args(formulation):
    return [a for s in [*SETS, f"model.formulation={formulation}"] for a in ("--set", s)]


@pytest.mark.parametrize("formulation", ["thesis", "sliding"])
def test_restart_reproduces_the_uninterrupted_history(formulation, shared_tmp, capsys, comm):
    case = load_case("bias-extension", overrides=[*SETS, f"model.formulation={formulation}"])
    full_out, full_dir = run_case(case, shared_tmp / "full", comm)
    assert full_out.status == "completed" and full_out.steps > STOP_AFTER
    stopped = shared_tmp / "stopped"
    with pytest.raises(Stop):
        run_case(case, stopped, comm, on_step=stop_when(lambda row: row["step"] == STOP_AFTER))
    comm.barrier()
    assert not (stopped / "summary.json").exists()
    assert len(read_history(stopped / "history.csv")["step"]) == STOP_AFTER
    ck = sorted((stopped / CHECKPOINT_DIR).iterdir())
    assert [p.name for p in ck] == ["step-000006"]  # older checkpoints are removed
    assert sorted(p.name for p in ck[0].iterdir()) == sorted(
        ["meta.json", "frames.pkl", *[f"rank-{r:05d}.npz" for r in range(comm.size)]]
    )
    # the command line goes on from step 6
    rc = main(["run", "bias-extension", "--out", str(stopped), *_args(formulation), "--restart"])
    capsys.readouterr()
    assert rc == 0
    comm.barrier()
    _compare(read_history(full_dir / "history.csv"), read_history(stopped / "history.csv"), comm)
    summary = json.loads((stopped / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["restarted_from_step"] == 6
    assert summary["steps"] == full_out.steps
    assert summary["newton_iterations"] == full_out.newton_iterations
    # the first run's fields are kept; the restarted run's go beside them
    assert (stopped / "fields" / "displacement.bp").is_dir()
    assert (stopped / "fields" / "restart-step000006" / "displacement.bp").is_dir()


@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="needs a checkpoint of several ranks")
def test_a_checkpoint_of_two_ranks_restarts_on_one(shared_tmp, comm):
    """The values are keyed by input node and cell indices, not by the partition."""
    from dolfinx_preform.cases.bias_extension import BiasExtension
    from dolfinx_preform.checkpoint import find_checkpoint, read_meta, restore

    case = load_case("bias-extension", overrides=SETS)
    full, _ = run_case(case, shared_tmp / "full", comm)
    with pytest.raises(Stop):
        stop = stop_when(lambda row: row["step"] == STOP_AFTER)
        run_case(case, shared_tmp / "stopped", comm, on_step=stop)
    comm.barrier()
    if comm.rank == 0:
        self_comm = MPI.COMM_SELF
        ck = find_checkpoint(shared_tmp / "stopped", self_comm)
        meta = read_meta(ck, self_comm)
        assert meta["ranks"] == comm.size
        run = BiasExtension(case, self_comm)
        u_n, u_nm1 = run.system.create_vector(), run.system.create_vector()
        state = restore(run, ck, meta, u_n, u_nm1)
        out = run.run(resume=state)
        assert out.status == "completed" and out.steps == full.steps
        for col in ("elongation", "force", "center_half_angle", "min_jacobian"):
            a = np.array([r[col] for r in full.history])
            b = np.array([r[col] for r in out.history])
            # serial against two ranks: the project's 1e-8 relative
            np.testing.assert_allclose(b, a, rtol=1e-8, atol=1e-12, err_msg=col)
    comm.barrier()


def test_restart_without_a_checkpoint_is_a_bad_input(shared_tmp, capsys, comm):
    missing = shared_tmp / "missing"
    line = one_line_exit_2(
        ["run", "bias-extension", "--out", str(missing), "--restart"], capsys, comm, "--restart"
    )
    comm.barrier()
    assert not missing.exists()
    if comm.rank == 0:
        assert "not a run directory" in line
    # a run that wrote no checkpoint
    out = shared_tmp / "run"
    small = ["--set", "mesh.cell=2/3", "--set", "loading.max_elongation=0.02", "--quiet"]
    assert main(["run", "bias-extension", "--out", str(out), *small]) == 0
    comm.barrier()
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    capsys.readouterr()
    line = one_line_exit_2(
        ["run", "bias-extension", "--out", str(out), *small, "--restart"], capsys, comm, "--restart"
    )
    if comm.rank == 0:
        assert "holds no checkpoint" in line and "output.checkpoint_every >= 1" in line
    comm.barrier()
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_restart_with_another_case_is_a_bad_input(shared_tmp, capsys, comm):
    case = load_case("bias-extension", overrides=SETS)
    out = shared_tmp / "stopped"
    with pytest.raises(Stop):
        run_case(case, out, comm, on_step=stop_when(lambda row: row["step"] == 4))
    comm.barrier()
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    for change, field in [
        ("mesh.cell=1/3", "mesh.cell"),
        ("model.formulation=sliding", "model.formulation"),
        ("loading.max_elongation=0.3", "loading.max_elongation"),
    ]:
        args = [a for s in [*SETS, change] for a in ("--set", s)]
        line = one_line_exit_2(
            ["run", "bias-extension", "--out", str(out), *args, "--restart"], capsys, comm, field
        )
        if comm.rank == 0:
            assert "must be the same case as the run being restarted" in line
        comm.barrier()
        assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    # how often to checkpoint may change
    args = [a for s in [*SETS, "output.checkpoint_every=2"] for a in ("--set", s)]
    assert main(["run", "bias-extension", "--out", str(out), *args, "--quiet", "--restart"]) == 0
    capsys.readouterr()
