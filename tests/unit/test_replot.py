"""``preform plot``: re-draw a finished, stopped or killed run."""

import os

from dolfinx_preform.cli import main

SMALL = ["--set", "mesh.cell=2/3", "--set", "loading.max_elongation=0.04", "--quiet"]


def test_replot_a_run_and_a_killed_one(shared_tmp, capsys, comm):
    run = shared_tmp / "run"
    assert main(["run", "bias-extension", "--out", str(run), "--set", "output.plots=false",
                 *SMALL]) == 0  # fmt: skip
    comm.barrier()
    assert not (run / "force.png").exists()
    assert main(["plot", str(run)]) == 0
    out = capsys.readouterr().out
    comm.barrier()
    for name in ("force.png", "center_angle.png", "deformed_final.png"):
        assert (run / name).read_bytes()[:4] == b"\x89PNG"
        if comm.rank == 0:
            assert f"wrote {run / name}" in out
    if comm.rank == 0:  # a killed run: no summary.json, no final state
        os.remove(run / "summary.json")
        os.remove(run / "final_state.npz")
    comm.barrier()
    assert main(["plot", str(run), "--out", str(shared_tmp / "pics")]) == 0
    comm.barrier()
    assert (shared_tmp / "pics" / "force.png").is_file()
    assert not (shared_tmp / "pics" / "deformed_final.png").exists()


def test_replot_bad_directory(shared_tmp, capsys, comm):
    assert main(["plot", str(shared_tmp)]) == 2
    err = capsys.readouterr().err
    if comm.rank == 0:
        assert err.startswith("preform: error: run_dir: ") and err.count("\n") == 1
