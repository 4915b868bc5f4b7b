"""Load-step studies: definition checks, one table, and resuming without recomputing."""

import csv
import os

import numpy as np
import pytest

from dolfinx_preform.cli import main
from dolfinx_preform.exceptions import InputError
from dolfinx_preform.study import Study

BASE = {"mesh.cell": "2/3", "loading.max_elongation": 0.04, "output.fields": False}


def _write(path, text, comm):
    if comm.rank == 0:
        path.write_text(text)
    comm.barrier()


def test_grid_and_zip_members():
    s = Study("bias-extension", {"medium.E1": [5, 10], "mesh.cell": ["1/2", "1/3"]}, settings=BASE)
    assert [m.id for m in s.members] == ["m000", "m001", "m002", "m003"]
    assert s.cases[1].mesh.cell == 1 / 3 and s.cases[2].medium.E1 == 10.0
    z = Study("bias-extension", {"medium.E1": [5, 10], "medium.E2": [30, 40]}, mode="zip")
    assert [(c.medium.E1, c.medium.E2) for c in z.cases] == [(5.0, 30.0), (10.0, 40.0)]
    a = Study("bias-extension", {"medium.E1": np.array([5.0, 7.5])}, settings={"mesh.cell": 0.5})
    assert [c.medium.E1 for c in a.cases] == [5.0, 7.5]
    assert '"medium.E1" = [5.0, 7.5]' in a.to_toml()
    with pytest.raises(InputError, match=r"^parameters\.mesh\.cell: .* is not a list"):
        Study("bias-extension", {"mesh.cell": "1/3"})


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('[parameters]\n"medium.E1" = [5.0]\n[extra]\n', "extra: unknown key"),
        ("[parameters]\n", "parameters: empty"),
        ('[parameters]\n"medium.E1" = []\n', "parameters.medium.E1: [] is empty"),
        ('[parameters]\n"medium.E1" = 5.0\n', "parameters.medium.E1: 5.0 is not a list"),
        ('[parameters]\n"medium.E9" = [1.0]\n', "medium.E9: unknown key"),
        ('[parameters]\n"medium.nu1" = [0.1, 0.7]\n', "medium.nu1: 0.7 must be"),
        ('mode = "zip"\n[parameters]\n"medium.E1" = [1.0]\n"medium.E2" = [1.0, 2.0]\n',
         "parameters: lists of lengths [1, 2]"),
        ('case = "drape-me"\n[parameters]\n"medium.E1" = [1.0]\n', "case: 'drape-me' is not"),
        ('mode = "all"\n[parameters]\n"medium.E1" = [1.0]\n', "mode: \"all\" is not allowed"),
    ],
)  # fmt: skip
def test_bad_study_files(text, field, shared_tmp, comm):
    path = shared_tmp / "s.toml"
    _write(path, text, comm)
    with pytest.raises(InputError) as e:
        Study.from_toml(path)
    assert str(e.value).startswith(field), str(e.value)
    assert "\n" not in str(e.value)


def test_bad_study_on_the_command_line(shared_tmp, capsys, comm):
    path = shared_tmp / "s.toml"
    _write(path, '[parameters]\n"medium.E1" = [-1.0]\n', comm)
    out = shared_tmp / "never"
    assert main(["study", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    comm.barrier()
    assert not out.exists()
    if comm.rank == 0:
        assert err.count("\n") == 1 and err.startswith("preform: error: medium.E1: ")
        assert "study member m000" in err


def test_study_runs_resumes_and_tabulates(shared_tmp, capsys, comm):
    path = shared_tmp / "study.toml"
    _write(
        path,
        'case = "bias-extension"\n[set]\n"mesh.cell" = "2/3"\n"loading.max_elongation" = 0.04\n'
        '"output.fields" = false\n"output.plots" = false\n'
        "[parameters.medium]\nE1 = [5.0, 10.0]\n",
        comm,
    )
    out = shared_tmp / "out"
    assert main(["study", str(path), "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    comm.barrier()
    members = out / "members"
    stamp = {m: (members / m / "summary.json").stat().st_mtime_ns for m in ("m000", "m001")}
    table = list(csv.DictReader((out / "study.csv").open()))
    assert {r["member"] for r in table} == {"m000", "m001"}
    assert list(table[0])[:4] == ["member", "medium.E1", "status", "step"]
    by = {m: [float(r["force"]) for r in table if r["member"] == m] for m in ("m000", "m001")}
    assert by["m001"][-1] > by["m000"][-1] > 0  # the stiffer medium pulls harder
    assert (out / "study.png").is_file() and (out / "study.json").is_file()
    if comm.rank == 0:
        assert "m001  medium.E1 = 10.0: completed" in text

    # interrupt m001: a run cut short has its history but no summary.json
    comm.barrier()
    if comm.rank == 0:
        os.remove(members / "m001" / "summary.json")
    comm.barrier()
    study = Study.from_toml(path)
    result = study.run(out, comm)
    assert result.reused == ["m000"] and result.ran == ["m001"]
    assert (members / "m000" / "summary.json").stat().st_mtime_ns == stamp["m000"]
    assert (members / "m001" / "summary.json").stat().st_mtime_ns != stamp["m001"]
    again = list(csv.DictReader((out / "study.csv").open()))
    clock = "wall_time"  # the only column that differs between two runs of a member
    assert [{k: v for k, v in r.items() if k != clock} for r in again] == [
        {k: v for k, v in r.items() if k != clock} for r in table
    ]

    # everything finished: nothing is recomputed
    result = study.run(out, comm)
    assert result.ran == [] and result.reused == ["m000", "m001"]

    # another study cannot resume into this directory
    other = Study("bias-extension", {"medium.E1": [7.0]}, settings=BASE)
    with pytest.raises(InputError, match=r"^out: .* holds a different study"):
        other.run(out, comm)
