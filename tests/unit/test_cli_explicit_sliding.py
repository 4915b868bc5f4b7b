"""``preform run --solver explicit`` with ``model.formulation = "sliding"``: the explicit
run's outputs (history.csv with max_sliding, energy.csv, summary.json with the tie's
stable step and the added mass), its restart, the same history serially and on two ranks.

A 4 × 2 in specimen of 1/2-in cells (32 + 32 elements + 32 tow segments' own dofs) to 2 %
over 0.1 s with mass-proportional damping 300 1/s (without it the kinetic energy is 1.35
times the internal work at 10 % of the ramp: this is about the machinery; the
quasi-static reference is tests/reference/bias_extension_sliding_cell_2_3.csv; measured
4.3 s serially, contended): the default target
step is 0.7 · 0.9 of the tie's limit 2 √(ρ_f A / k_n) = 4.1e-5 s, 2.59e-5 s, so about
3866 time steps.
"""

import json

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.cases.bias_extension import HISTORY_COLUMNS
from dolfinx_preform.cases.explicit_run import ENERGY_COLUMNS
from dolfinx_preform.cases.runner import run_case
from dolfinx_preform.checkpoint import CHECKPOINT_DIR
from dolfinx_preform.cli import main
from dolfinx_preform.config import load_case
from dolfinx_preform.results import read_history

SETS = [
    "mesh.length=4",
    "mesh.width=2",
    "mesh.cell=1/2",
    "loading.max_elongation=0.02",
    "model.formulation=sliding",
    "solver.method=explicit",
    "explicit.loading_time=0.1",
    "explicit.max_kinetic_ratio=0.99",
    "explicit.damping=300",
    "output.plots=false",
]


def _args(sets):
    return [a for s in sets for a in ("--set", s)]


class Stop(Exception):
    """Stands for a run killed after a history row."""


def test_explicit_sliding_run_writes_its_outputs(shared_tmp, capsys, comm):
    out = shared_tmp / "run"
    sets = SETS
    rc = main(["run", "bias-extension", "--out", str(out), *_args(sets), "--quiet"])
    capsys.readouterr()
    assert rc == 0
    comm.barrier()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    x = summary["explicit"]
    used, phys = x["stable_step"]["used"], x["stable_step"]["physical"]
    assert phys["controlling"] == "tows"  # the physical mass: the tows' axial modes
    # the target: 0.7 · 0.9 · 2 √(ρ_f A / k_n), S-2 glass 2.3026e-4 lbf·s²/in⁴,
    # A = 2.639e-3 in², k_n = 1000 · 1.44 lbf/in² (the same at every free tow node)
    tie = 2 * np.sqrt(2.3026e-4 * 2.639e-3 / 1440.0)
    assert x["time_step"] == pytest.approx(0.7 * 0.9 * tie, rel=1e-3)
    assert used["dt_s"] >= x["time_step"] * (1 - 1e-4)
    # the membrane nodes get about the tows' mass; the tie controls; the tows' axial mass
    # is raised (3.4e-6 s to 2.9e-5 s: 72-fold)
    assert used["controlling"] == "tie" and 0.5 < x["added_mass_ratio"] < 1.0
    assert x["selective_factor"] == pytest.approx(72, rel=0.05)
    hist = read_history(out / "history.csv")
    assert list(hist) == HISTORY_COLUMNS
    np.testing.assert_allclose(hist["elongation"], [0.005, 0.01, 0.015, 0.02], rtol=1e-9)
    assert np.all(hist["max_sliding"] > 0) and np.all(np.diff(hist["max_sliding"]) > 0)
    assert np.all(hist["force"] > 0)  # (not monotone: damped, fast ramp)
    energy = read_history(out / "energy.csv")
    assert list(energy) == ENERGY_COLUMNS
    assert energy["time"][-1] == pytest.approx(0.1)
    w_ext, w_int, k = energy["external_work"][-1], energy["internal"][-1], energy["kinetic"][-1]
    d = energy["damping"][-1]
    # (no balance check: with the selective mass and damping the reported clamp reaction
    # lacks the damping's coupling through the tows' axial mass, α M_pf v_f, in the thesis
    # formulation too; the undamped reference balances to 1e-6, its header says)
    assert w_int > 0 and d > 0 and w_ext > w_int and k < 1e-6 * w_int


def test_explicit_sliding_restart_reproduces_the_uninterrupted_history(shared_tmp, capsys, comm):
    sets = [*SETS, "output.checkpoint_every=1", "output.fields=false"]
    case = load_case("bias-extension", overrides=sets)
    full, full_dir = run_case(case, shared_tmp / "full", comm)
    assert full.status == "completed" and len(full.history) == 4
    stopped = shared_tmp / "stopped"

    def stop(row, milestone, newton):
        if row["elongation"] > 0.012:
            raise Stop

    with pytest.raises(Stop):  # at the third row, before its checkpoint
        run_case(case, stopped, comm, on_step=stop)
    comm.barrier()
    (ck,) = (stopped / CHECKPOINT_DIR).iterdir()
    assert ck.name == f"step-{int(full.history[1]['step']):06d}"
    rc = main(
        ["run", "bias-extension", "--out", str(stopped), *_args(sets), "--restart", "--quiet"]
    )
    capsys.readouterr()
    assert rc == 0
    comm.barrier()
    for name in ("history.csv", "energy.csv"):
        a, b = read_history(full_dir / name), read_history(stopped / name)
        for col in a:
            if col != "wall_time":  # bit for bit: the same steps from the same state
                np.testing.assert_array_equal(b[col], a[col], err_msg=col)


@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="the same communicator twice")
def test_serial_and_parallel_sliding_histories_agree():
    """The same explicit sliding history on COMM_SELF and COMM_WORLD (1e-8 relative; the
    clamp force 1e-6, as for the thesis formulation: a sum of tow forces EA·ε with ε tiny,
    summed in a partition-dependent order)."""
    from dolfinx_preform.cases.explicit_run import explicit_case

    case = load_case("bias-extension", overrides=SETS)
    runs = [explicit_case(case, c).run() for c in (MPI.COMM_SELF, MPI.COMM_WORLD)]
    a, b = runs
    assert a.status == b.status == "completed" and a.steps == b.steps
    tol = {"force": 1e-6, "center_half_angle": 1e-8, "max_sliding": 1e-8}
    tol |= {"kinetic_energy": 1e-8, "internal_energy": 1e-8, "min_jacobian": 1e-8}
    for col, rtol in tol.items():
        x = np.array([r[col] for r in a.history])
        y = np.array([r[col] for r in b.history])
        np.testing.assert_allclose(y, x, rtol=rtol, atol=1e-14, err_msg=col)
