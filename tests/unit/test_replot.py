"""``preform plot``: re-draw a finished, stopped or killed run."""

import os
import shutil
from pathlib import Path

import numpy as np

from dolfinx_preform.cli import main

REPO = Path(__file__).resolve().parents[2]

SMALL = ["--set", "mesh.cell=2/3", "--set", "loading.max_elongation=0.04", "--quiet"]


def test_replot_a_run_and_a_killed_one(shared_tmp, capsys, comm):
    run = shared_tmp / "run"
    assert main(["run", "bias-extension", "--out", str(run), "--set", "output.plots=false",
                 *SMALL]) == 0  # fmt: skip
    comm.barrier()
    assert not (run / "force.png").exists()
    comm.barrier()  # every rank has looked before rank 0 draws it
    assert main(["plot", str(run)]) == 0
    out = capsys.readouterr().out
    comm.barrier()
    assert "note:" not in out  # every picture drawn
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
    out = capsys.readouterr().out
    if comm.rank == 0:  # the picture it could not draw is named, with why
        assert "note: deformed_final.png not drawn: no final_state.npz" in out, out


def test_replot_bad_directory(shared_tmp, capsys, comm):
    assert main(["plot", str(shared_tmp)]) == 2
    err = capsys.readouterr().err
    if comm.rank == 0:
        assert err.startswith("preform: error: run_dir: ") and err.count("\n") == 1


DRAPE = ["--set", "mesh.cell=0.5", "--set", "loading.max_penetration=0.2", "--set",
         "loading.output_levels=[0.1]", "--set", "output.fields=false", "--quiet"]  # fmt: skip
DRAPE_PICTURES = ("curves.png", "drape.png", "shear_map.png", "wrinkling_map.png")


def test_replot_a_drape_run_and_a_killed_one(shared_tmp, capsys, comm):
    """A drape run's pictures are re-drawn the same from its files; a killed one (no
    summary, no levels.npz, no shear_profile.csv) gets them from its newest checkpoint."""
    run = shared_tmp / "drape"
    assert main(["run", "drape", "--out", str(run), *DRAPE]) == 0
    comm.barrier()
    drawn = {name: (run / name).read_bytes() for name in DRAPE_PICTURES}
    # the levels and pictures through the one atomic writer: readable by all, as the
    # other results (levels.npz was 0600 before session 24: mkstemp's mode)
    for name in ("levels.npz", *DRAPE_PICTURES):
        assert (run / name).stat().st_mode & 0o777 == 0o644, name
    comm.barrier()  # every rank has looked before rank 0 removes them
    if comm.rank == 0:
        for name in DRAPE_PICTURES:
            os.remove(run / name)
    comm.barrier()
    assert main(["plot", str(run)]) == 0
    out = capsys.readouterr().out
    comm.barrier()
    assert "note:" not in out  # every picture drawn
    for name in DRAPE_PICTURES:  # the same data, the same pictures
        assert (run / name).read_bytes() == drawn[name], name
        if comm.rank == 0:
            assert f"wrote {run / name}" in out
    if comm.rank == 0:  # levels without wrinkling (older checkpoints): no map, a note
        with np.load(run / "levels.npz") as z:
            arrays = {k: z[k] for k in z.files}
        arrays["wrinkling"][:] = np.nan
        np.savez_compressed(run / "levels.npz", **arrays)
    comm.barrier()
    flat = shared_tmp / "drape-flat"
    assert main(["plot", str(run), "--out", str(flat)]) == 0
    out = capsys.readouterr().out
    comm.barrier()
    assert not (flat / "wrinkling_map.png").exists() and (flat / "drape.png").is_file()
    if comm.rank == 0:
        assert "note: wrinkling_map.png not drawn: its last output level carries no" in out
    # no crossing touches the punch all round at 0.2 in (README): no profile picture
    assert not (run / "shear_profile.png").exists()
    if comm.rank == 0:  # killed: only history.csv, case.toml and the checkpoints are left
        for name in ("summary.json", "levels.npz", "shear_profile.csv"):
            os.remove(run / name)
    comm.barrier()
    pics = shared_tmp / "drape-pics"
    assert main(["plot", str(run), "--out", str(pics)]) == 0
    comm.barrier()
    for name in DRAPE_PICTURES:
        assert (pics / name).read_bytes()[:4] == b"\x89PNG", name
    if comm.rank == 0:  # killed before its first checkpoint: the curves and a note
        shutil.rmtree(run / "checkpoints")
    comm.barrier()
    bare = shared_tmp / "drape-bare"
    capsys.readouterr()
    assert main(["plot", str(run), "--out", str(bare)]) == 0
    out = capsys.readouterr().out
    comm.barrier()
    assert sorted(p.name for p in bare.iterdir()) == ["curves.png"]
    if comm.rank == 0:
        notes = [ln for ln in out.splitlines() if ln.startswith("note: ")]
        assert len(notes) == 1 and "drape.png" in notes[0], out
        assert "no output level in levels.npz or a complete checkpoint" in notes[0]


def test_replot_draws_the_drape_s_shear_profile_again(shared_tmp, capsys, comm):
    """The demo's case at cell 1/2 in to 1.0 in has crossings on the punch at both output
    levels: the re-plot's shear_profile.png is the run's, also when the CSV holds no row
    of a set at some level (it keeps crossings only); a CSV that is not one is refused
    in one line."""
    run = shared_tmp / "profiled"
    sets = ["--set", "mesh.cell=0.5", "--set", "loading.max_penetration=1.0", "--set",
            "loading.output_levels=[0.75]", "--set", "output.fields=false", "--quiet"]  # fmt: skip
    config = str(REPO / "demos" / "drape_clamped.toml")
    assert main(["run", "drape", "--config", config, "--out", str(run), *sets]) == 0
    comm.barrier()
    drawn = (run / "shear_profile.png").read_bytes()
    pics = shared_tmp / "profiled-pics"
    assert main(["plot", str(run), "--out", str(pics)]) == 0
    comm.barrier()
    assert (pics / "shear_profile.png").read_bytes() == drawn
    if comm.rank == 0:  # the 0.75 in level's axis rows gone: the panel stays, empty there
        lines = (run / "shear_profile.csv").read_text().splitlines()
        kept = [ln for ln in lines if not ln.startswith("0.75,axis,")]
        assert len(kept) < len(lines)
        (run / "shear_profile.csv").write_text("\n".join(kept) + "\n")
    comm.barrier()
    assert main(["plot", str(run), "--out", str(pics)]) == 0
    comm.barrier()
    assert (pics / "shear_profile.png").read_bytes()[:4] == b"\x89PNG"
    if comm.rank == 0:
        (run / "shear_profile.csv").write_text("not,a,profile\n")
    comm.barrier()
    capsys.readouterr()
    assert main(["plot", str(run), "--out", str(pics)]) == 2
    err = capsys.readouterr().err
    if comm.rank == 0:
        assert err.startswith("preform: error: run_dir: ") and err.count("\n") == 1
        assert "shear_profile.csv" in err
