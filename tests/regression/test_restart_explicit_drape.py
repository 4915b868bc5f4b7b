"""``preform run drape --solver explicit --restart``: a stopped explicit drape goes on
from its last checkpoint to the uninterrupted run's history (issue 7 §2).

Three reduced drapes (cell 1/2 in, 256 + 256 elements, at the case's own mass and punch
speed, 10 history rows, a checkpoint every 2 rows, stopped by an exception from
``on_step`` at row 3, so that row 3 is past the checkpoint and is computed again):

* ``lumped``: the punch to 0.001 in, a row every 0.0001 in (330 time steps of 3.05e-6
  s). The punch pushes the blank during the first ~0.00045 s of travel (rows 1 to 3 have
  a punch force, measured), so the restart at row 2 goes on in contact;
* ``selective``: the selective tow mass, the punch to 0.01 in, a row every 0.001 in (320
  steps of 3.13e-5 s); the restarted mass is re-assembled from the checkpointed
  direction (refreshed at steps 20 and 60 before the checkpoint at step 64);
* ``friction``: the selective variant with the holder pressed on at 0.05 psi and
  friction 0.3 (stick-slip): the checkpoint at row 2 holds elastic slips of up to
  5.5e-6 in (measured; the test asserts > 1e-6) and the positions they were committed
  at. Leaving either out of the restore fails the bit-for-bit comparison (checked).

The restarted histories and energy traces must equal the uninterrupted ones bit for bit,
serially and under ``mpiexec -n 2``, on both DOLFINx stacks: there is no linear solve
that depends on the partition history (the selective mass's Cholesky solve is the same
factorisation of the same matrix), and the mesh is partitioned the same way on every
run (PT-SCOTCH with one thread, :data:`~dolfinx_preform.mesh.SCOTCH_THREADS`; with
threads, Debian's DOLFINx 0.9 at two ranks once in about 17 builds swapped the ranks'
halves, and the friction variant's internal energy then parted by 1.1e-10 relative in a
CI run). A checkpoint of one number of ranks restarted on another is compared to the
project's 1e-8.
"""

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.cases.drape import HISTORY_COLUMNS
from dolfinx_preform.cases.drape_explicit import (
    DRAPE_ENERGY_COLUMNS,
    ExplicitDrape,
    run_drape_explicit,
)
from dolfinx_preform.cases.drape_explicit_restart import restore_explicit_drape
from dolfinx_preform.cases.runner import run_case
from dolfinx_preform.checkpoint import CHECKPOINT_DIR, find_checkpoint, read_meta
from dolfinx_preform.cli import main
from dolfinx_preform.config import load_case
from dolfinx_preform.results import read_history

from ..conftest import serial_only
from .restart_support import Stop, files, one_line_exit_2, stop_after_rows

BASE = [
    "mesh.cell=0.5",
    "solver.method=explicit",
    "output.checkpoint_every=2",
    "output.plots=true",
]
VARIANTS = {
    "lumped": {"travel": 0.001, "row": 0.0001, "sets": []},
    # the stick-slip friction: the holder pressed on at 0.05 psi, μ 0.3 (the elastic slips
    # and the positions they were committed at are in the checkpoint; rows fall between
    # the commits, every 10 steps)
    "friction": {
        "travel": 0.01,
        "row": 0.001,
        "sets": ["explicit.mass=selective", "tools.friction=0.3", "tools.holder_pressure=0.05"],
    },
    "selective": {"travel": 0.01, "row": 0.001, "sets": ["explicit.mass=selective"]},
}


def _sets(name):
    v = VARIANTS[name]
    return [
        *BASE,
        f"loading.max_penetration={v['travel']}",
        f"explicit.row_interval={v['row']}",
        f"loading.output_levels=[{2 * v['row']}]",  # a picture frame in the checkpoint
        *v["sets"],
    ]


def _args(sets):
    return [a for s in sets for a in ("--set", s)]


def _compare(full, restarted):
    """Bit for bit, every column but the wall time."""
    assert list(full) == list(restarted)
    first = next(iter(full))
    assert len(full[first]) == len(restarted[first]) > 0
    for col in full:
        if col != "wall_time":  # seconds: not reproducible
            np.testing.assert_array_equal(restarted[col], full[col], err_msg=col)


@pytest.fixture(scope="module", params=sorted(VARIANTS))
def runs(request, tmp_path_factory):
    """A variant uninterrupted, and stopped at row 3 (checkpoint at row 2); a copy of the
    stopped run's checkpoint (the restart replaces it)."""
    comm = MPI.COMM_WORLD
    name = request.param
    root = tmp_path_factory.mktemp(f"xdrape-{name}") if comm.rank == 0 else None
    root = Path(comm.bcast(root, root=0))
    case = load_case("drape", overrides=_sets(name))
    full, full_dir = run_case(case, root / "full", comm)
    with pytest.raises(Stop):
        run_case(case, root / "stopped", comm, on_step=stop_after_rows(3))
    comm.barrier()
    if comm.rank == 0:
        copy = root / "checkpoint-copy" / CHECKPOINT_DIR
        shutil.copytree(root / "stopped" / CHECKPOINT_DIR, copy)
    comm.barrier()
    return name, case, full, full_dir, root


def test_explicit_drape_restart_reproduces_the_uninterrupted_history(runs, capsys, comm):
    name, _case, full, full_dir, root = runs
    stopped = root / "stopped"
    assert full.status == "completed" and len(full.history) == 10
    if name == "lumped":  # the restart goes on in contact (see the module docstring)
        assert all(r["punch_force"] > 0 for r in full.history[:3])
    if name == "friction" and comm.rank == 0:  # the plates hold the blank by elastic slips
        ck = next((stopped / CHECKPOINT_DIR).iterdir())
        with np.load(ck / "rank-00000.npz") as data:
            slips = [data[k] for k in data.files if "elastic_slip" in k]
        assert slips and np.abs(slips[0]).max() > 1e-6
    assert not (stopped / "summary.json").exists()
    assert len(read_history(stopped / "history.csv")["step"]) == 3
    row2 = int(full.history[1]["step"])
    (ck,) = (stopped / CHECKPOINT_DIR).iterdir()  # the one of row 2; row 3's not written
    assert ck.name == f"step-{row2:06d}"
    if comm.rank == 0:  # the picture frame of the output level at row 2
        frames = pickle.loads((ck / "frames.pkl").read_bytes())
        assert [f["penetration"] for f in frames] == [full.history[1]["penetration"]]
    rc = main(["run", "drape", "--out", str(stopped), *_args(_sets(name)), "--restart", "--quiet"])
    capsys.readouterr()
    assert rc == 0
    comm.barrier()
    for f in ("history.csv", "energy.csv"):
        a, b = read_history(full_dir / f), read_history(stopped / f)
        _compare(a, b)
    energy = read_history(stopped / "energy.csv")
    assert list(energy) == DRAPE_ENERGY_COLUMNS
    assert np.all(np.diff(energy["time"]) > 0)  # no duplicate row
    assert list(read_history(stopped / "history.csv")) == HISTORY_COLUMNS
    summary = json.loads((stopped / "summary.json").read_text())
    ref = json.loads((full_dir / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["restarted_from_step"] == row2
    assert ref["restarted_from_step"] is None
    x, y = summary["explicit"], ref["explicit"]
    assert x["time_steps"] == y["time_steps"] == full.steps
    assert x["min_time_step"] == pytest.approx(y["min_time_step"], rel=1e-10)
    for key in ("max_kinetic_ratio", "max_kinetic_share_of_punch_work"):
        v = y["quasi_static"][key]  # null: inf (K / U with U <= 0 at a check: lumped)
        assert x["quasi_static"][key] == (None if v is None else pytest.approx(v, rel=1e-10))
    assert x["max_energy_balance_error"] == pytest.approx(y["max_energy_balance_error"], rel=1e-10)
    for key, value in y["energies"].items():
        assert x["energies"][key] == pytest.approx(value, rel=1e-10, abs=1e-20), key
    assert (stopped / "fields" / f"restart-step{row2:06d}" / "displacement.bp").is_dir()
    assert (stopped / "drape.png").is_file()


@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="needs a checkpoint of several ranks")
def test_a_two_rank_explicit_drape_checkpoint_restarts_on_one(runs, comm):
    """The values are keyed by input node and cell numbers (and the per-rank punch work
    summed), not by the partition."""
    _name, case, full, _full_dir, root = runs
    if comm.rank == 0:
        self_comm = MPI.COMM_SELF
        ck = find_checkpoint(root / "checkpoint-copy", self_comm)
        meta = read_meta(ck, self_comm)
        assert meta["ranks"] == comm.size
        xrun = ExplicitDrape(case, self_comm)
        out = xrun.run(resume=restore_explicit_drape(xrun, ck, meta))
        assert out.status == "completed" and out.steps == full.steps
        for col in ("penetration", "punch_force", "punch_work", "kinetic_energy", "drawin_edge"):
            a = np.array([r[col] for r in full.history])
            b = np.array([r[col] for r in out.history])
            np.testing.assert_allclose(b, a, rtol=1e-8, atol=1e-14, err_msg=col)
    comm.barrier()


@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="restarts on several ranks")
def test_a_serial_explicit_drape_checkpoint_restarts_on_two_ranks(runs, capsys, comm):
    name, case, full, _full_dir, root = runs
    out = root / "serial-stopped"
    if comm.rank == 0:
        with pytest.raises(Stop):
            run_drape_explicit(case, out, MPI.COMM_SELF, on_step=stop_after_rows(3))
    comm.barrier()
    rc = main(["run", "drape", "--out", str(out), *_args(_sets(name)), "--restart", "--quiet"])
    capsys.readouterr()
    assert rc == 0
    hist = read_history(out / "history.csv")
    for col in ("penetration", "punch_force", "punch_work", "kinetic_energy", "drawin_edge"):
        a = np.array([r[col] for r in full.history])
        np.testing.assert_allclose(hist[col], a, rtol=1e-8, atol=1e-14, err_msg=col)


def test_explicit_drape_restart_bad_inputs(runs, shared_tmp, capsys, comm):
    """No checkpoint, or another case than the checkpoint's: one line, exit 2, nothing
    touched."""
    name, _case, _full, full_dir, root = runs
    if name != "lumped":
        pytest.skip("the checks do not depend on the mass")
    sets = _sets(name)
    missing = shared_tmp / "missing"
    line = one_line_exit_2(
        ["run", "drape", "--solver", "explicit", "--out", str(missing), "--restart"],
        capsys,
        comm,
        "--restart",
    )
    comm.barrier()
    assert not missing.exists()
    if comm.rank == 0:
        assert "not a run directory" in line
    target = root / "checkpoint-copy-run"
    if comm.rank == 0:
        shutil.copytree(root / "stopped", target, ignore=shutil.ignore_patterns("fields"))
    comm.barrier()
    before = files(target)
    for change, field in [
        ("solver.method=implicit", "solver.method"),  # the implicit drape's restart
        ("explicit.damping=1", "explicit.damping"),
        ("mesh.cell=0.25", "mesh.cell"),
    ]:
        line = one_line_exit_2(
            ["run", "drape", "--out", str(target), *_args([*sets, change]), "--restart"],
            capsys,
            comm,
            field,
        )
        if comm.rank == 0:
            assert "must be the same case as the run being restarted" in line
        comm.barrier()
        assert files(target) == before
    # an uninterrupted run's directory with its checkpoints removed: nothing to go on from
    bare = root / "bare"
    if comm.rank == 0:
        shutil.copytree(full_dir, bare, ignore=shutil.ignore_patterns(CHECKPOINT_DIR, "fields"))
    comm.barrier()
    before = files(bare)
    one_line_exit_2(
        ["run", "drape", "--out", str(bare), *_args(sets), "--restart"], capsys, comm, "--restart"
    )
    comm.barrier()
    assert files(bare) == before


KILL = [
    "mesh.cell=0.5",
    "solver.method=explicit",
    "loading.max_penetration=0.01",
    "loading.output_levels=[0.005]",
    "explicit.row_interval=0.0005",
    "output.checkpoint_every=3",
    "output.plots=false",
]


@serial_only()
def test_explicit_drape_killed_with_kill_9_then_restarted(tmp_path, capsys):
    """``kill -9`` mid-run (after seven rows, maybe while a checkpoint or an energy row is
    being written), then ``--restart``: the uninterrupted history and energy trace, bit
    for bit (3276 time steps, 20 rows)."""
    full, full_dir = run_case(load_case("drape", overrides=KILL), tmp_path / "full")
    assert full.status == "completed" and len(full.history) == 20
    exe = Path(sys.executable).with_name("preform")
    out = tmp_path / "killed"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "HYDRA_"))}
    cmd = [str(exe), "run", "drape", "--out", str(out), *_args(KILL), "--quiet"]
    child = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    history = out / "history.csv"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and child.poll() is None:
            if history.exists() and history.read_bytes().count(b"\n") >= 8:  # header + 7
                break
            time.sleep(0.01)
        assert child.poll() is None, "the run ended before it could be killed"
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert not (out / "summary.json").exists()
    r = subprocess.run([*cmd, "--restart"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    for f in ("history.csv", "energy.csv"):
        _compare(read_history(full_dir / f), read_history(out / f))
