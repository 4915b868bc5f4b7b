"""``preform run --restart`` for the drape and for explicit runs: a stopped run goes on
from its last checkpoint to the uninterrupted run's history.

The drape is the reduced one of ``test_drape.py`` (cell 1/2 in, 256 + 256 elements, the
punch to 0.2 in: 10 steps), a checkpoint every 2 steps, stopped after step 5 (row 5 is
past the last checkpoint, at step 4, and is computed again). The explicit run is the
4 × 2 in bias specimen of ``test_cli_explicit.py`` (cell 1/2 in, to 2 %: 2390 time steps,
4 history rows, selective mass), a checkpoint at every row, stopped at row 3.

Serially the restarted histories equal the uninterrupted ones bit for bit. Under
``mpiexec -n 2`` the drape is compared to 1e-10 relative with an absolute floor of 1e-9
times the column's largest value: two uninterrupted two-rank drapes already differ that
much (MUMPS on two ranks is not bitwise reproducible; measured in rows before any
restart: 3.4e-10 relative, 1.1e-16 absolute on the tows' largest strain of 3.3e-7, and
4.5e-11 relative on the punch force), far below the Newton tolerance solver.atol = 1e-8
lbf. The explicit run has no linear solve of that kind (measured: bit for bit at two ranks
too; compared to 1e-10 relative).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.cases.runner import run_case
from dolfinx_preform.checkpoint import CHECKPOINT_DIR
from dolfinx_preform.cli import main
from dolfinx_preform.config import load_case
from dolfinx_preform.results import read_history

from ..conftest import serial_only
from .restart_support import Stop, files, one_line_exit_2, stop_when

DRAPE = [
    "mesh.cell=0.5",
    "loading.max_penetration=0.2",
    "loading.output_levels=[0.1]",
    "output.checkpoint_every=2",
    "output.plots=false",
]
EXPLICIT = [
    "mesh.length=4",
    "mesh.width=2",
    "mesh.cell=1/2",
    "loading.max_elongation=0.02",
    "solver.method=explicit",
    "output.checkpoint_every=1",
    "output.plots=false",
]


def _args(sets):
    return [a for s in sets for a in ("--set", s)]


def _compare(full, restarted, comm, *, floor=0.0):
    assert list(full) == list(restarted)
    first = next(iter(full))
    assert len(full[first]) == len(restarted[first]) > 0
    for col in full:
        if col == "wall_time":  # seconds: not reproducible
            continue
        a, b = np.asarray(full[col]), np.asarray(restarted[col])
        if comm.size == 1:
            np.testing.assert_array_equal(b, a, err_msg=col)
        else:
            atol = floor * float(np.abs(a[np.isfinite(a)]).max(initial=0.0))
            np.testing.assert_allclose(b, a, rtol=1e-10, atol=atol, err_msg=col)


def _restart_and_compare(stopped, sets, full_dir, capsys, comm) -> dict:
    """``preform run drape --restart`` on ``stopped``; its history must be the
    uninterrupted run's (in ``full_dir``). Returns the restarted run's summary."""
    rc = main(["run", "drape", "--out", str(stopped), *_args(sets), "--restart", "--quiet"])
    capsys.readouterr()
    assert rc == 0
    comm.barrier()
    _compare(
        read_history(full_dir / "history.csv"),
        read_history(stopped / "history.csv"),
        comm,
        floor=1e-9,  # two-rank MUMPS: see the module docstring
    )
    return json.loads((stopped / "summary.json").read_text())


@pytest.fixture(scope="module")
def drape_runs(tmp_path_factory):
    """The reduced drape uninterrupted, and stopped after step 5 (checkpoint at 4)."""
    comm = MPI.COMM_WORLD
    root = tmp_path_factory.mktemp("drape") if comm.rank == 0 else None
    root = comm.bcast(root, root=0)
    case = load_case("drape", overrides=DRAPE)
    full, full_dir = run_case(case, root / "full", comm)
    with pytest.raises(Stop):
        run_case(case, root / "stopped", comm, on_step=stop_when(lambda r: r["step"] == 5))
    comm.barrier()
    return case, full, full_dir, root / "stopped"


def test_drape_restart_reproduces_the_uninterrupted_history(drape_runs, capsys, comm):
    _case, full, full_dir, stopped = drape_runs
    assert full.status == "completed" and full.steps == 10
    assert not (stopped / "summary.json").exists()
    assert len(read_history(stopped / "history.csv")["step"]) == 5
    ck = sorted((stopped / CHECKPOINT_DIR).iterdir())
    assert [p.name for p in ck] == ["step-000004"]  # older checkpoints are removed
    summary = _restart_and_compare(stopped, DRAPE, full_dir, capsys, comm)
    assert summary["status"] == "completed" and summary["restarted_from_step"] == 4
    assert summary["steps"] == full.steps
    assert summary["newton_iterations"] == full.newton_iterations
    assert summary["attempts"] == full.attempts
    assert (stopped / "fields" / "restart-step000004" / "displacement.bp").is_dir()


#: The clamped drape to 0.5 in with a Newton limit that rejects attempts: at step 6 a
#: predicted attempt fails, so the velocity predictor rests for 5 steps and is still
#: resting at the checkpoint of step 8 (measured with the stick-slip friction: 17 steps,
#: 23 attempts, rejected attempts at steps 1, 6, 7, 8 and 9). The run carries the
#: friction's elastic slips too: restarted without them, it fails (checked). The limit is
#: 5 iterations because every attempt then ends at least 3 times away from the residual
#: tolerance (1e-6 and more when rejected): with 6, one attempt at step 12 ended at 1.14e-8
#: against solver.atol = 1e-8, and the two-rank runs on DOLFINx 0.9, whose residuals
#: differ from run to run at that level (MUMPS), then took different step paths.
CLAMPED = [
    "mesh.cell=0.5",
    "medium.bending_stiffness=3.4e-6",
    "tools.friction=0.3",
    "tools.holder_pressure=0.05",
    "tows.compression_ratio=1",
    "solver.max_iterations=5",
    # free (the restart of the free run; DRAPE's is the default's, SYMMETRIC's below the
    # eliminated one's with stall 4): SYMMETRIC takes the first five and the last two
    "solver.impose_symmetry=false",
    "loading.max_penetration=0.5",
    "output.checkpoint_every=2",
    "output.fields=false",
    "output.plots=false",
]


@pytest.mark.parametrize(
    ("extra", "stop", "kept"),
    [([], 9, "predictor_rest"), (["solver.step_ceiling=0.9"], 21, "step_cap")],
    ids=["predictor-rest", "step-ceiling"],
)
def test_drape_restart_keeps_the_step_state(extra, stop, kept, shared_tmp, capsys, comm):
    """What the next steps depend on is part of the checkpoint: a run stopped after step
    ``stop`` and restarted from the checkpoint before it repeats the uninterrupted history
    (serially bit for bit).

    * ``predictor_rest``: the accepted steps left without the velocity predictor.
    * ``step_cap``: the hold of ``solver.step_ceiling`` after a failure. With it on,
      CLAMPED takes 39 steps in 41 attempts (17 in 23 without: measured serially), the
      growth after the first failure held to the cap, which rises by 2 % a step;
      restored without the cap, step 21 would grow by 1.5 instead of 1.02 (with the
      restore of the cap removed, this test failed: tried)."""
    sets = [*CLAMPED, *extra]
    case = load_case("drape", overrides=sets)
    full, full_dir = run_case(case, shared_tmp / f"{kept}-full", comm)
    assert full.status == "completed" and full.attempts > full.steps
    stopped = shared_tmp / f"{kept}-stopped"
    with pytest.raises(Stop):
        run_case(case, stopped, comm, on_step=stop_when(lambda r: r["step"] == stop))
    comm.barrier()
    ckpt = stopped / CHECKPOINT_DIR / f"step-{stop - 1:06d}"
    assert json.loads((ckpt / "meta.json").read_text())[kept]  # a rest > 0, a cap set
    summary = _restart_and_compare(stopped, sets, full_dir, capsys, comm)
    assert summary["restarted_from_step"] == stop - 1
    assert summary["attempts"] == full.attempts


def test_an_older_checkpoint_without_elastic_slips_is_refused(shared_tmp, capsys, comm):
    """With friction, ``tools.friction_law = "stick_slip"`` (the default) carries each
    node's elastic slip in the checkpoint. A checkpoint written before that law existed
    (no ``friction_law`` in its case, which therefore counts as the slip-rate law it ran
    with, and no slips) cannot go on with the default: one line naming the field, exit
    2, nothing touched. (Restarted with ``tools.friction_law=slip_rate`` it is the same
    case: ``tests/unit/test_checkpoint.py``.)"""
    sets = [*CLAMPED[:5], "loading.max_penetration=0.2", *CLAMPED[-3:]]
    case = load_case("drape", overrides=[*sets, "tools.friction_law=slip_rate"])
    stopped = shared_tmp / "older-checkpoint"
    with pytest.raises(Stop):
        run_case(case, stopped, comm, on_step=stop_when(lambda r: r["step"] == 3))
    comm.barrier()
    (ck,) = (stopped / CHECKPOINT_DIR).iterdir()
    if comm.rank == 0:  # what the session-8 code wrote: no friction_law, no stick_length
        meta_file = ck / "meta.json"
        meta = json.loads(meta_file.read_text())
        for key in ("friction_law", "stick_length"):
            del meta["case"]["tools"][key]
        meta_file.write_text(json.dumps(meta))
    comm.barrier()
    before = files(stopped)
    argv = ["run", "drape", "--out", str(stopped), *_args(sets), "--restart"]
    line = one_line_exit_2(argv, capsys, comm, "tools.friction_law")
    if comm.rank == 0:
        assert '"stick_slip" differs from the checkpointed run\'s "slip_rate"' in line
    comm.barrier()
    assert files(stopped) == before


@serial_only()
def test_drape_killed_with_kill_9_then_restarted(drape_runs, tmp_path, capsys):
    """``kill -9`` mid-run (after five rows, maybe while a checkpoint is being written),
    then ``preform run drape --restart``: the uninterrupted history, bit for bit."""
    _case, _full, full_dir, _stopped = drape_runs
    exe = Path(sys.executable).with_name("preform")
    out = tmp_path / "killed"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "HYDRA_"))}
    cmd = [str(exe), "run", "drape", "--out", str(out), *_args(DRAPE), "--quiet"]
    child = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    history = out / "history.csv"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and child.poll() is None:
            if history.exists() and history.read_bytes().count(b"\n") >= 6:  # header + 5
                break
            time.sleep(0.01)
        assert child.poll() is None, "the run ended before it could be killed"
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert not (out / "summary.json").exists()
    r = subprocess.run([*cmd, "--restart"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    _compare(read_history(full_dir / "history.csv"), read_history(history), MPI.COMM_SELF)


@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="needs a checkpoint of several ranks")
def test_a_two_rank_drape_checkpoint_restarts_on_one(drape_runs, comm):
    """The drape's values are keyed by input node and cell numbers, not the partition."""
    from dolfinx_preform.cases.drape import Drape
    from dolfinx_preform.cases.drape_restart import restore_drape
    from dolfinx_preform.checkpoint import find_checkpoint, read_meta

    case, full, _full_dir, stopped = drape_runs
    if comm.rank == 0:
        self_comm = MPI.COMM_SELF
        ck = find_checkpoint(stopped, self_comm)
        meta = read_meta(ck, self_comm)
        assert meta["ranks"] == comm.size
        run = Drape(case, self_comm)
        out = run.run(resume=restore_drape(run, ck, meta))
        assert out.status == "completed" and out.steps == full.steps
        for col in ("penetration", "punch_force", "pole_half_angle", "max_tow_strain"):
            a = np.array([r[col] for r in full.history])
            b = np.array([r[col] for r in out.history])
            # serial against two ranks: the project's 1e-8 relative
            np.testing.assert_allclose(b, a, rtol=1e-8, atol=1e-15, err_msg=col)
    comm.barrier()


def test_drape_restart_bad_inputs(drape_runs, shared_tmp, capsys, comm):
    """No checkpoint, or another case than the checkpoint's: one line, exit 2, nothing
    touched."""
    stopped = drape_runs[3]
    missing = shared_tmp / "missing"
    line = one_line_exit_2(
        ["run", "drape", "--out", str(missing), "--restart"], capsys, comm, "--restart"
    )
    comm.barrier()
    assert not missing.exists()
    if comm.rank == 0:
        assert "not a run directory" in line
    before = files(stopped)
    for change, field in [
        ("mesh.cell=0.25", "mesh.cell"),
        ("loading.max_penetration=0.3", "loading.max_penetration"),
        ("tools.friction=0.2", "tools.friction"),
    ]:
        line = one_line_exit_2(
            ["run", "drape", "--out", str(stopped), *_args([*DRAPE, change]), "--restart"],
            capsys,
            comm,
            field,
        )
        if comm.rank == 0:
            assert "must be the same case as the run being restarted" in line
        comm.barrier()
        assert files(stopped) == before
    # a drape's checkpoint is not a bias-extension run's
    one_line_exit_2(
        ["run", "bias-extension", "--out", str(stopped), "--restart"], capsys, comm, "case"
    )
    comm.barrier()
    assert files(stopped) == before


def test_explicit_restart_reproduces_the_uninterrupted_history(shared_tmp, capsys, comm):
    case = load_case("bias-extension", overrides=EXPLICIT)
    full, full_dir = run_case(case, shared_tmp / "full", comm)
    assert full.status == "completed" and len(full.history) == 4
    stopped = shared_tmp / "stopped"
    with pytest.raises(Stop):  # at the third row, before its checkpoint
        run_case(case, stopped, comm, on_step=stop_when(lambda r: r["elongation"] > 0.012))
    comm.barrier()
    assert len(read_history(stopped / "history.csv")["step"]) == 3
    (ck,) = (stopped / CHECKPOINT_DIR).iterdir()
    second_row_step = int(full.history[1]["step"])
    assert ck.name == f"step-{second_row_step:06d}"
    rc = main(
        ["run", "bias-extension", "--out", str(stopped), *_args(EXPLICIT), "--restart", "--quiet"]
    )
    capsys.readouterr()
    assert rc == 0
    comm.barrier()
    for name in ("history.csv", "energy.csv"):
        _compare(read_history(full_dir / name), read_history(stopped / name), comm)
    summary = json.loads((stopped / "summary.json").read_text())
    ref = json.loads((full_dir / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["restarted_from_step"] == second_row_step
    x, y = summary["explicit"], ref["explicit"]
    assert x["time_steps"] == y["time_steps"]
    for key in ("max_kinetic_ratio",):
        assert x["quasi_static"][key] == pytest.approx(y["quasi_static"][key], rel=1e-10)
    assert x["selective_lag"] == pytest.approx(y["selective_lag"], rel=1e-10)
    for key, value in y["energies"].items():
        assert x["energies"][key] == pytest.approx(value, rel=1e-10, abs=1e-14), key

    # another case than the checkpoint's is a bad input, and nothing is touched
    before = files(stopped)
    for change, field in [
        ("solver.method=implicit", "solver.method"),
        ("explicit.damping=1", "explicit.damping"),
    ]:
        argv = ["run", "bias-extension", "--out", str(stopped), *_args([*EXPLICIT, change])]
        line = one_line_exit_2(
            [*argv, "--restart"],
            capsys,
            comm,
            field,
        )
        if comm.rank == 0:
            assert "must be the same case as the run being restarted" in line
        comm.barrier()
        assert files(stopped) == before

    if comm.size > 1:  # a checkpoint of two ranks restarts on one
        from dolfinx_preform.cases.explicit_restart import restore_explicit
        from dolfinx_preform.cases.explicit_run import explicit_case
        from dolfinx_preform.checkpoint import find_checkpoint, read_meta

        if comm.rank == 0:
            self_comm = MPI.COMM_SELF
            ck = find_checkpoint(stopped, self_comm)
            meta = read_meta(ck, self_comm)
            assert meta["ranks"] == comm.size
            sim = explicit_case(case, self_comm)
            out = sim.run(resume=restore_explicit(sim, ck, meta))
            assert out.status == "completed" and out.steps == full.steps
            for col in ("elongation", "force", "center_half_angle", "kinetic_energy"):
                a = np.array([r[col] for r in full.history])
                b = np.array([r[col] for r in out.history])
                np.testing.assert_allclose(b, a, rtol=1e-8, atol=1e-15, err_msg=col)
        comm.barrier()


#: The clamped drape with the symmetry eliminated (``solver.symmetry_method``, the
#: default with ``impose_symmetry``): 12 steps to 0.8 in (measured), checkpoints every 3.
SYMMETRIC = [
    *CLAMPED[:5],
    "solver.stall_iterations=4",
    "solver.impose_symmetry=true",
    "loading.max_penetration=0.8",
    "output.checkpoint_every=3",
    *CLAMPED[-2:],
]


def test_drape_restart_with_the_symmetry_eliminated_is_bit_for_bit(shared_tmp, capsys, comm):
    """On the reduced system u = S ũ every rank factorises with sequential MUMPS
    (``REDUCED_MUMPS``): stopped after step 8 and restarted from its checkpoint of step
    6, the run repeats the uninterrupted history bit for bit, serially and at two ranks
    on both DOLFINx stacks (parallel MUMPS on the reduced matrix parted two identical
    two-rank runs in the last digits: measured). At two ranks this needs the mesh
    partitioned the same way on every run (:data:`~dolfinx_preform.mesh.SCOTCH_THREADS`):
    with PT-SCOTCH's threads, Debian's DOLFINx 0.9 once in about 17 builds swapped the
    ranks' halves (measured), and one CI run's uninterrupted drape then took 13 steps
    where the restarted one took 12."""
    case = load_case("drape", overrides=SYMMETRIC)
    full, full_dir = run_case(case, shared_tmp / "sym-full", comm)
    assert full.status == "completed"
    stopped = shared_tmp / "sym-stopped"
    with pytest.raises(Stop):
        run_case(case, stopped, comm, on_step=stop_when(lambda r: r["step"] == 8))
    comm.barrier()
    rc = main(["run", "drape", "--out", str(stopped), *_args(SYMMETRIC), "--restart", "--quiet"])
    capsys.readouterr()
    assert rc == 0
    comm.barrier()
    a, b = read_history(full_dir / "history.csv"), read_history(stopped / "history.csv")
    assert list(a) == list(b) and len(a["step"]) == len(b["step"]) == full.steps
    for col in a:
        if col != "wall_time":  # seconds: not reproducible
            np.testing.assert_array_equal(np.asarray(b[col]), np.asarray(a[col]), err_msg=col)
    summary = json.loads((stopped / "summary.json").read_text())
    assert summary["restarted_from_step"] == 6
    assert summary["symmetry_errors"]["diagonal_mirror"] < 1e-14
