"""``preform run --solver explicit``: the implicit run's outputs plus energy.csv, the
quasi-static check enforced and reported, bad explicit settings refused (issue 5)."""

import json
import math

import numpy as np
import pytest

from dolfinx_preform.cases.bias_extension import HISTORY_COLUMNS
from dolfinx_preform.cases.explicit_run import ENERGY_COLUMNS
from dolfinx_preform.cli import main
from dolfinx_preform.config import load_case
from dolfinx_preform.results import read_history

# a 4 × 2 in specimen of 1/2-in cells (32 + 32 elements) to 2 %: 2390 steps of 1.8e-4 s
# over the default loading time 1.5 s · √((2/3) / (1/2)) · √(8 / 128) = 0.433 s (the step
# count does not depend on the elongation); measured K / W_int at most 4.2 %
SMALL = [
    *("--set", "mesh.length=4", "--set", "mesh.width=2", "--set", "mesh.cell=1/2"),
    *("--set", "loading.max_elongation=0.02", "--quiet"),
]


def test_explicit_run_writes_the_implicit_outputs_and_the_energies(shared_tmp, capsys, comm):
    out = shared_tmp / "run"
    rc = main(["run", "bias-extension", "--solver", "explicit", "--out", str(out), *SMALL])
    text = capsys.readouterr().out
    assert rc == 0
    comm.barrier()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["final_elongation"] == pytest.approx(0.02)
    assert summary["parameters"]["solver"]["method"] == "explicit"
    x = summary["explicit"]
    assert x["mass"] == "selective"
    assert x["time_steps"] == summary["steps"] > 1000
    # the default target step is half the membrane's stable step (4.2e-4 s at cell 2/3)
    assert x["time_step"] == pytest.approx(0.5 * x["stable_step"]["physical"]["membrane_s"])
    q = x["quasi_static"]
    assert q["passed"] and 0.0 < q["max_kinetic_ratio"] < q["allowed"] == 0.05
    hist = read_history(out / "history.csv")
    assert list(hist) == HISTORY_COLUMNS
    # rows every 0.5 % of elongation (explicit.row_interval) and at the output levels
    np.testing.assert_allclose(hist["elongation"], [0.005, 0.01, 0.015, 0.02], rtol=1e-9)
    assert np.all(hist["newton_iterations"] == 0)
    assert np.all(np.diff(hist["force"]) > 0)
    energy = read_history(out / "energy.csv")
    assert list(energy) == ENERGY_COLUMNS
    assert energy["time"][-1] == pytest.approx(x["loading_time"])
    assert x["loading_time"] == pytest.approx(1.5 * math.sqrt(4 / 3) * 0.25, rel=1e-12)
    # energy balance at the end: W_ext = W_int + K (undamped), to the scheme's O(dt²)
    w_ext, w_int, k = energy["external_work"][-1], energy["internal"][-1], energy["kinetic"][-1]
    assert w_int > 0 and abs(w_ext - w_int - k) < 1e-4 * w_ext
    assert (out / "case.toml").is_file() and (out / "force.png").is_file()
    assert (out / "fields").is_dir()
    assert 'method = "explicit"' in (out / "case.toml").read_text()
    if comm.rank == 0:
        assert "status: completed" in text and "explicit time steps" in text


def test_a_run_that_is_not_quasi_static_fails_and_keeps_its_files(shared_tmp, capsys, comm):
    """Over 0.06 s instead of 0.433 s the kinetic energy grows to ~(0.433 / 0.06)² × 4 %
    of the internal work (K / W ∝ 1 / T²): the check stops the run, exit code 1."""
    out = shared_tmp / "fast"
    args = [*SMALL, "--set", "explicit.loading_time=0.06"]
    rc = main(["run", "bias-extension", "--solver", "explicit", "--out", str(out), *args])
    capsys.readouterr()
    assert rc == 1
    comm.barrier()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["reason"].startswith("not quasi-static")
    assert summary["explicit"]["quasi_static"]["passed"] is False
    energy = read_history(out / "energy.csv")
    assert energy["kinetic_ratio"][-1] > 0.05
    assert (out / "history.csv").is_file()


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--set", "explicit.safety=1.5"], "explicit.safety"),
        (["--set", "explicit.loading_time=-1"], "explicit.loading_time"),
        (["--set", "explicit.mass=heavy"], "explicit.mass"),
        (["--set", "explicit.check_every=55"], "explicit.check_every"),
        (["--set", "explicit.max_kinetic_ratio=0"], "explicit.max_kinetic_ratio"),
        (["--set", "explicit.damping=-1"], "explicit.damping"),
        (["--set", "explicit.dt=1"], "explicit.dt"),
        (["--solver", "verlet"], "preform run"),
    ],
)
def test_bad_explicit_input(args, field, shared_tmp, capsys, comm):
    out = shared_tmp / "never"
    argv = ["run", "bias-extension", "--out", str(out), *args]
    if "--solver" not in args:
        argv += ["--solver", "explicit"]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    comm.barrier()
    assert not out.exists()
    if comm.rank == 0:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(f"preform: error: {field}"), lines[0]


def test_explicit_section_round_trips_and_defaults():
    case = load_case("bias-extension")
    assert case.solver.method == "implicit"
    x = case.explicit
    assert (x.loading_time, x.mass, x.target_step, x.safety) == (0.0, "selective", 0.0, 0.9)
    assert (x.commit_every, x.check_every, x.max_kinetic_ratio) == (10, 50, 0.05)
    lumped = load_case("bias-extension", overrides=["explicit.mass=lumped"])
    from dolfinx_preform.config import case_to_dict

    assert "target_step" not in case_to_dict(lumped)["explicit"]  # plays no part
