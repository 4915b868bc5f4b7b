"""Calibration: a curve made by the solver with known parameters is recovered."""

import json
import tomllib

import numpy as np
import pytest

import dolfinx_preform as dp
from dolfinx_preform.calibration import parameter_bounds, read_curve
from dolfinx_preform.cli import main
from dolfinx_preform.exceptions import InputError

COARSE = ["--set", "mesh.cell=2/3", "--set", "loading.initial_step=0.02",
          "--set", "loading.max_step=0.02"]  # fmt: skip


def _write(path, text, comm):
    if comm.rank == 0:
        path.write_text(text)
    comm.barrier()


def test_read_curve(shared_tmp, comm):
    good = shared_tmp / "good.csv"
    _write(good, "# measured\nelongation,force,note\n0.05,0.2,a\n0.10,0.5,b\n", comm)
    e, f = read_curve(good)
    assert e.tolist() == [0.05, 0.1] and f.tolist() == [0.2, 0.5]
    for n, (text, match) in enumerate(
        [
            ("elongation,load\n0.1,1\n", "no 'force' column"),
            ("elongation,force\n0.1,1\n0.1,2\n", "elongation: must be strictly increasing"),
            ("elongation,force\n0.1,x\n", "line 2"),
            ("elongation,force\n", "no data rows"),
        ]
    ):
        bad = shared_tmp / f"bad{n}.csv"  # a new file each: other ranks may still read the last
        _write(bad, text, comm)
        with pytest.raises(InputError, match=match):
            read_curve(bad)


def test_bounds_come_from_the_schema():
    case = dp.build_case()
    lo, hi = parameter_bounds(case, "medium.E1")
    assert 0 < lo < 1e-4 and hi == np.inf
    lo, hi = parameter_bounds(case, "medium.nu1")
    assert -1 < lo < -0.99 and 0.49 < hi < 0.5
    lo, hi = parameter_bounds(case, "solver.min_qp_jacobian")  # pydantic bounds [1e-4, 1)
    assert lo == 1e-4 and 0.99 < hi < 1
    with pytest.raises(InputError, match=r"^medium\.E9: unknown key"):
        parameter_bounds(case, "medium.E9")
    with pytest.raises(InputError, match="only real parameters"):
        parameter_bounds(case, "output.fields")


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--fit", "medium.E9"], "medium.E9"),
        (["--fit", "output.fields"], "output.fields"),
        (["--fit", "medium.E1", "--start", "medium.E1=-3"], "start.medium.E1"),
        (["--fit", "medium.E1", "--start", "medium.E2=3"], "start.medium.E2"),
        (["--fit", "medium.E1", "--max-evaluations", "0"], "max_evaluations"),
        (["--fit", "medium.E1", "--tolerance", "2"], "tolerance"),
        (["--fit", "medium.E1", "--curve", "/nonexistent.csv"], "/nonexistent.csv"),
    ],
)
def test_bad_calibration_input(args, field, shared_tmp, capsys, comm):
    curve = shared_tmp / "c.csv"
    _write(curve, "elongation,force\n0.05,0.2\n", comm)
    out = shared_tmp / "never"
    argv = ["calibrate", "bias-extension", "--curve", str(curve), "--out", str(out), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    comm.barrier()
    assert not out.exists()
    if comm.rank == 0:
        assert err.count("\n") == 1 and err.startswith(f"preform: error: {field}"), err


def test_recovers_known_parameters(shared_tmp, capsys, comm):
    """E1 = 10 psi and nu1 = 0.1 (the thesis' stage 1) from a start 20 % and 30 % off.

    The "measured" curve is the solver's own, on the same coarse mesh (cell 2/3 in) but
    with its default adaptive load steps (0.005 growing by 1.5), while the fit uses fixed
    0.02 steps (cheaper). Up to 12 % the medium stays in stage 1, where the forces of the
    two step sequences agree to about 1e-8 lbf (measured: the fit then lands within 1e-5
    of both values after 21 model runs); 2 % is the issue's bar.
    """
    truth = dp.run(
        dp.build_case(
            "bias-extension",
            {
                "mesh.cell": "2/3",
                "loading.max_elongation": 0.12,
                "loading.output_levels": [0.04, 0.08, 0.12],
                "output.fields": False,
                "output.plots": False,
            },
        ),
        shared_tmp / "truth",
        comm,
    )
    h = truth.history
    keep = np.isin(np.round(h["elongation"], 12), [0.04, 0.08, 0.12])
    curve = shared_tmp / "measured.csv"
    points = zip(h["elongation"][keep].tolist(), h["force"][keep].tolist(), strict=True)
    rows = "".join(f"{e!r},{f!r}\n" for e, f in points)
    _write(curve, "elongation,force\n" + rows, comm)
    out = shared_tmp / "fit"
    rc = main(["calibrate", "bias-extension", "--curve", str(curve), "--fit", "medium.E1",
               "--fit", "medium.nu1", "--start", "medium.E1=12", "--start", "medium.nu1=0.13",
               "--max-evaluations", "12", "--out", str(out), "--quiet", *COARSE])  # fmt: skip
    text, err = capsys.readouterr()
    comm.barrier()
    assert rc == 0, err
    report = json.loads((out / "calibration.json").read_text())
    fit = {k: v["fit"] for k, v in report["parameters"].items()}
    assert fit["medium.E1"] == pytest.approx(10.0, rel=0.02)
    assert fit["medium.nu1"] == pytest.approx(0.1, rel=0.02)
    assert report["residual"]["rms_relative"] < 0.01
    assert all(v["sensitivity"] > 0 for v in report["parameters"].values())
    assert report["evaluations"] <= 12 + 2 * 12  # the budget plus the Jacobian's runs
    case = tomllib.loads((out / "fitted_case.toml").read_text())
    assert case["medium"]["E1"] == fit["medium.E1"]
    assert (out / "calibration.png").read_bytes()[:4] == b"\x89PNG"
    assert not [p for p in out.iterdir() if p.name.startswith(".evaluations")]
    if comm.rank == 0:
        assert "medium.E1 = " in text and "RMS relative error" in text
