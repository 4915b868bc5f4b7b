"""``preform run`` and ``preform show-config``: outputs, exit codes, bad inputs."""

import json

import pytest

from dolfinx_preform.cli import main

SMALL = ["--set", "mesh.cell=2/3", "--set", "loading.max_elongation=0.05", "--quiet"]


def test_run_completes_and_writes_results(shared_tmp, capsys, comm):
    out = shared_tmp / "run"
    rc = main(["run", "bias-extension", "--out", str(out), *SMALL])
    text = capsys.readouterr().out
    assert rc == 0
    comm.barrier()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["final_elongation"] == pytest.approx(0.05)
    lines = (out / "history.csv").read_text().splitlines()
    assert lines[0].startswith("step,elongation,displacement,force,center_half_angle,")
    assert len(lines) == summary["steps"] + 1
    assert (out / "case.toml").is_file() and (out / "force.png").is_file()
    if comm.rank == 0:
        assert "status: completed" in text


def test_run_refuses_a_used_directory(shared_tmp, capsys, comm):
    out = shared_tmp / "run"
    assert main(["run", "bias-extension", "--out", str(out), *SMALL]) == 0
    comm.barrier()
    before = (out / "history.csv").read_bytes()
    capsys.readouterr()
    assert main(["run", "bias-extension", "--out", str(out), *SMALL]) == 2
    err = capsys.readouterr().err
    if comm.rank == 0:
        assert err.startswith("preform: error: out: ") and "holds another run" in err
    assert (out / "history.csv").read_bytes() == before


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--set", "mesh.cel=0.5"], "mesh.cel"),
        (["--set", "mesh.cell=0.17"], "mesh.cell"),
        (["--set", "mesh.cell=-1"], "mesh.cell"),
        (["--set", "loading.max_elongation=1.5"], "loading.max_elongation"),
        (["--set", "loading.max_elongation=abc"], "loading.max_elongation"),
        (["--set", "medium.eps_stage3=-0.2"], "medium.eps_stage3"),
        (["--set", "solver.max_iterations=0"], "solver.max_iterations"),
        (["--set", "nothing"], "--set"),
        (["--config", "/nonexistent/case.toml"], "/nonexistent/case.toml"),
    ],
)
def test_run_bad_input(args, field, shared_tmp, capsys, comm):
    out = shared_tmp / "never"
    rc = main(["run", "bias-extension", "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc == 2
    comm.barrier()
    assert not out.exists()
    if comm.rank == 0:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(f"preform: error: {field}"), lines[0]


def test_show_config_round_trips(shared_tmp, capsys, comm):
    assert main(["show-config", "bias-extension", "--set", "mesh.cell=1/3"]) == 0
    text = capsys.readouterr().out
    if comm.rank == 0:
        assert "cell = 0.3333333333333333" in text
        (shared_tmp / "case.toml").write_text(text)
    comm.barrier()
    assert main(["show-config", "bias-extension", "--config", str(shared_tmp / "case.toml")]) == 0
    again = capsys.readouterr().out
    if comm.rank == 0:
        assert again == text
