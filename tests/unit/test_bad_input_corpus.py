"""The bad-input corpus: command line, case files and the Python API.

Every entry must give exit code 2 (the command line) or one InputError (the API), with
exactly one line that names the field and states what is allowed ("must ...", "allowed
...", "required"), no traceback, and nothing written that looks like a result: the run
directory is not created, or an existing one is left byte for byte as it was.

The per-module tests (test_cli.py, test_cli_run.py, test_config.py, test_results.py)
check the individual messages; this corpus checks the contract across all entry points,
with the inputs those modules do not cover. Property-based tests of the parameter
validation (hypothesis) are at the end.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dolfinx_preform.cli import main
from dolfinx_preform.exceptions import InputError

from ..conftest import serial_only

RANGE_WORDS = ("must", "allowed", "required")


def _snapshot(path: Path) -> dict[str, bytes] | None:
    if not path.exists():
        return None
    return {
        str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()
    }


def _check_line(line: str, field: str) -> None:
    assert line.startswith(f"preform: error: {field}"), line
    assert any(w in line for w in RANGE_WORDS), f"no allowed range in: {line}"


# --- the command line: preform run / show-config -----------------------------------------

# (arguments after "run bias-extension --out DIR", the field the line must name)
RUN_SET = [
    # negative / zero sizes
    (["--set", "mesh.cell=0"], "mesh.cell"),
    (["--set", "mesh.length=-16"], "mesh.length"),
    (["--set", "mesh.width=0"], "mesh.width"),
    (["--set", "tows.width=-0.21"], "tows.width"),
    (["--set", "tows.E=0"], "tows.E"),
    (["--set", "medium.thickness=0"], "medium.thickness"),
    # a cell that does not divide the specimen (length, then width for 30°)
    (["--set", "mesh.cell=0.3"], "mesh.cell"),
    (["--set", "mesh.fiber_angle=30"], "mesh.cell"),
    # a tow wider than its spacing (2 · cell · sin(fiber_angle) = 0.236 in at cell 1/6):
    # the field the user set is named
    (["--set", "tows.width=0.3"], "tows.width"),
    (["--set", "mesh.cell=1/8"], "mesh.cell"),  # spacing 0.177 in < 0.21 in
    # fiber angles out of range
    (["--set", "mesh.fiber_angle=90"], "mesh.fiber_angle"),
    (["--set", "mesh.fiber_angle=-5"], "mesh.fiber_angle"),
    (["--set", "medium.stage2_half_angle=50"], "medium.stage2_half_angle"),
    # wrong types
    (["--set", 'mesh.fiber_angle="45"'], "mesh.fiber_angle"),
    (["--set", "mesh.length=true"], "mesh.length"),
    (["--set", "tows.thickness=abc"], "tows.thickness"),
    (["--set", "solver.max_iterations=2.5"], "solver.max_iterations"),
    (["--set", "output.fields=1"], "output.fields"),
    (["--set", "loading.output_levels=0.1"], "loading.output_levels"),
    # not one of the choices
    (["--set", "tows.section=circle"], "tows.section"),
    (["--set", "solver.linear_solver=superlu"], "solver.linear_solver"),
    (["--set", "output.field_format=vtk"], "output.field_format"),
    (["--set", "model.formulation=explicit"], "model.formulation"),
    # material ranges
    (["--set", "medium.E1=-10"], "medium.E1"),
    (["--set", "medium.nu1=0.5"], "medium.nu1"),
    (["--set", "medium.capa=1.5"], "medium.capa"),
    (["--set", "model.k_slide=-1"], "model.k_slide"),
    # thresholds out of order
    (["--set", "medium.eps_stage3=-0.3"], "medium.eps_stage3"),
    (["--set", "medium.eps_stage2=0.1"], "medium.eps_stage2"),
    (
        ["--set", "medium.stage2_half_angle=30", "--set", "medium.stage3_half_angle=40"],
        "medium.stage3_half_angle",
    ),
    # impossible loads and steps
    (["--set", "loading.max_elongation=1.5"], "loading.max_elongation"),
    (["--set", "loading.max_elongation=0"], "loading.max_elongation"),
    (["--set", "loading.output_levels=[0.2, 0.1]"], "loading.output_levels[1]"),
    (["--set", "loading.output_levels=[0.5]"], "loading.output_levels[0]"),
    (["--set", "loading.min_step=0.01"], "loading.min_step"),
    (["--set", "loading.max_step=0.5"], "loading.max_step"),
    # solver and output
    (["--set", "solver.rtol=1"], "solver.rtol"),
    (["--set", "solver.petsc_options.ksp_rtol=nan"], "solver.petsc_options.ksp_rtol"),
    # a value PETSc itself refuses (a viewer named "true"): its error, not a traceback
    (["--set", "solver.petsc_options.snes_monitor=true"], "solver.petsc_options"),
    (["--set", "output.every=0"], "output.every"),
    (["--set", "output.checkpoint_every=-1"], "output.checkpoint_every"),
    # unknown keys, bad --set syntax
    (["--set", "tows.colour=1"], "tows.colour"),
    (["--set", "foo.bar=1"], "foo"),
    (["--set", "mesh.cell.x=1"], "mesh.cell.x"),
    (["--set", "medium"], "--set"),
    (["--set", "case=drape"], "case"),
    # the command line itself
    (["--frobnicate"], "preform"),
]

# TOML case files: (file content or a special, field; "{f}" stands for the file's path)
CASE_FILES = [
    (b"[mesh]\ncell = 1/6\n", "{f}"),  # TOML syntax error
    (b"[mesh\ncell = 0.5\n", "{f}"),  # TOML syntax error
    (b"[mesh]\ncolour = 'red'\n", "mesh.colour"),  # unknown key
    (b"[meshes]\ncell = 0.5\n", "meshes"),  # unknown section
    (b"[mesh]\ncell = '1/6'\n", "mesh.cell"),  # wrong type
    (b"mesh = 3\n", "mesh"),  # a value where a table belongs
    (b"case = 'drape'\n", "case"),  # another case
    (b"[loading]\noutput_levels = [0.1, 'x']\n", "loading.output_levels[1]"),
    (b"[medium]\neps_stage2 = -0.9\neps_stage3 = -0.8\n", "medium.eps_stage3"),
    (b"[tows]\nwidth = nan\n", "tows.width"),
    (b"\xff\xfe[mesh]\n", "{f}"),  # not UTF-8
    ("missing", "{f}"),  # no such file
    ("directory", "{f}"),  # a directory, not a file
]


def _run_bad(argv, field, out: Path, capsys, comm, before=None):
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 2
    comm.barrier()
    assert _snapshot(out) == before, "something was written"
    if comm.rank == 0:
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1, captured.err
        assert "Traceback" not in captured.err
        _check_line(lines[0], field)
    else:
        assert captured.err == ""


@pytest.mark.parametrize(("args", "field"), RUN_SET, ids=[f for _, f in RUN_SET])
def test_run_with_a_bad_setting(args, field, shared_tmp, capsys, comm):
    out = shared_tmp / "out"
    _run_bad(["run", "bias-extension", "--out", str(out), *args], field, out, capsys, comm)


# (arguments after "run drape --out DIR", the field the line must name)
DRAPE_SET = [
    (["--set", "tows.width=0.3"], "tows.width"),  # wider than its spacing, 0.236 in
    (["--set", "mesh.cell=1/8"], "mesh.cell"),  # spacing 0.177 in, narrower than the tows
    (["--set", "loading.max_step=0.01"], "loading.max_step"),  # < initial_step 0.02 in
    (["--set", "loading.output_levels=[3.0]"], "loading.output_levels[0]"),  # > 2.5 in
    (["--set", "loading.max_penetration=0"], "loading.max_penetration"),
    (["--set", "tools.punch_radius=5"], "tools.punch_radius"),  # wider than the opening
    (["--set", "mesh.length=12"], "mesh.length"),  # longer than the 10 in plates
]


@pytest.mark.parametrize(("args", "field"), DRAPE_SET, ids=[f for _, f in DRAPE_SET])
def test_drape_with_a_bad_setting(args, field, shared_tmp, capsys, comm):
    out = shared_tmp / "out"
    _run_bad(["run", "drape", "--out", str(out), *args], field, out, capsys, comm)


@pytest.mark.parametrize(
    ("args", "field"),
    [(["--set", "mesh.cell=0.3"], "mesh.cell"), (["--set", "medium.nu3=-1"], "medium.nu3")],
)
def test_show_config_with_a_bad_setting(args, field, shared_tmp, capsys, comm):
    _run_bad(["show-config", "bias-extension", *args], field, shared_tmp / "x", capsys, comm)


@pytest.mark.parametrize(
    ("content", "field"), CASE_FILES, ids=[f"file{i}" for i in range(len(CASE_FILES))]
)
def test_run_with_a_bad_case_file(content, field, shared_tmp, capsys, comm):
    f = shared_tmp / "case.toml"
    if comm.rank == 0:
        if content == "directory":
            f.mkdir()
        elif content != "missing":
            f.write_bytes(content)
    comm.barrier()
    out = shared_tmp / "out"
    argv = ["run", "bias-extension", "--config", str(f), "--out", str(out)]
    _run_bad(argv, field.format(f=f), out, capsys, comm)


def test_out_directory_that_holds_another_run(shared_tmp, capsys, comm):
    out = shared_tmp / "used"
    if comm.rank == 0:
        out.mkdir()
        (out / "history.csv").write_text("step,force\n1,0.5\n")
    comm.barrier()
    before = _snapshot(out)
    argv = ["run", "bias-extension", "--out", str(out), "--set", "mesh.cell=2/3"]
    _run_bad(argv, "out", out, capsys, comm, before=before)


def test_out_is_a_file_or_under_a_file(shared_tmp, capsys, comm):
    f = shared_tmp / "a-file"
    if comm.rank == 0:
        f.write_text("not a directory\n")
    comm.barrier()
    for out in (f, f / "run"):
        argv = ["run", "bias-extension", "--out", str(out), "--set", "mesh.cell=2/3"]
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2
        comm.barrier()
        assert f.read_text() == "not a directory\n"
        if comm.rank == 0:
            assert len(err.strip().splitlines()) == 1, err
            _check_line(err.strip(), "out")


def test_restart_into_a_directory_without_a_checkpoint(shared_tmp, capsys, comm):
    out = shared_tmp / "nothing-here"
    argv = ["run", "bias-extension", "--out", str(out), "--restart"]
    _run_bad(argv, "--restart", out, capsys, comm)


# --- real processes: the console script -----------------------------------------------


@serial_only()
@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["run", "bias-extension", "--set", "mesh.cell=0.3"], "mesh.cell"),
        (["run", "bias-extension", "--config", "missing.toml"], "missing.toml"),
        (["run", "bias-extension", "--restart"], "--restart"),
        (["mesh", "checkerboard", "--length", "16", "--width", "8", "--cell", "0"], "cell"),
        (["jamming-angle", "--tow-width", "0.3", "--tow-spacing", "0.25"], "tow_width"),
    ],
)
def test_console_script(args, field, tmp_path):
    exe = Path(sys.executable).with_name("preform")
    if not exe.exists():
        pytest.skip("console script not installed (run scripts/setup.sh)")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "HYDRA_", "OMPI_"))}
    extra = ["--out", "run"] if args[0] == "run" else []
    extra += ["-o", "x.msh"] if args[0] == "mesh" else []
    r = subprocess.run(
        [str(exe), *args, *extra], capture_output=True, text=True, cwd=tmp_path, env=env
    )
    assert r.returncode == 2, r.stderr
    assert r.stdout == ""
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    _check_line(lines[0], field)
    assert list(tmp_path.iterdir()) == []


# --- the Python API ---------------------------------------------------------------------


def _api_cases():
    from dolfinx_preform.config import LoadingConfig, MeshConfig, SolverConfig, load_case
    from dolfinx_preform.geometry import CheckerboardSpec, jamming_angle
    from dolfinx_preform.materials.reference import TransitionMediumParameters
    from dolfinx_preform.materials.tow import TowSection

    return [
        (lambda: TransitionMediumParameters(E2=-3.0), "E2"),
        (lambda: TransitionMediumParameters(nu2=0.5), "nu2"),
        (lambda: TransitionMediumParameters(eps_stage2=-0.9, eps_stage3=-0.8), "eps_stage3"),
        (lambda: TransitionMediumParameters(capa=0.0), "capa"),
        (lambda: TransitionMediumParameters(G=math.inf), "G"),
        (lambda: CheckerboardSpec(16.0, 8.0, 0.17), "cell"),
        (lambda: CheckerboardSpec(16.0, 8.0, 1 / 6, 95.0), "fiber_angle"),
        (lambda: CheckerboardSpec(-16.0, 8.0, 1 / 6), "length"),
        (lambda: CheckerboardSpec.from_tow_spacing(16.0, 8.0, -0.25), "tow_spacing"),
        (lambda: CheckerboardSpec.from_tow_spacing(8.0, 8.0, 0.3), "tow_spacing"),  # no fit
        (lambda: jamming_angle(0.3, 0.25), "tow_width"),  # a tow wider than its spacing
        (lambda: jamming_angle(0.21, 0.0), "tow_spacing"),
        (lambda: TowSection(E=-1.0), "tows.E"),
        (lambda: TowSection(shape="circle"), "tows.section"),
        (lambda: MeshConfig(cell=0.0), "mesh.cell"),
        (lambda: LoadingConfig(max_elongation=2.0), "loading.max_elongation"),
        (lambda: SolverConfig(cutback=1.0), "solver.cutback"),
        (lambda: load_case("double-dome"), "case"),
    ]


API = _api_cases()


@pytest.mark.parametrize(("make", "field"), API, ids=[f"{f}-{i}" for i, (_, f) in enumerate(API)])
def test_api_raises_one_input_error(make, field):
    with pytest.raises(InputError) as info:
        make()
    e = info.value
    assert e.field == field, str(e)
    text = str(e)
    assert "\n" not in text
    assert any(w in text for w in RANGE_WORDS), text


def test_api_run_case_refuses_a_used_directory(shared_tmp, comm):
    from dolfinx_preform.cases.runner import run_case
    from dolfinx_preform.config import load_case

    out = shared_tmp / "used"
    if comm.rank == 0:
        out.mkdir()
        (out / "summary.json").write_text("{}\n")
    comm.barrier()
    with pytest.raises(InputError) as info:
        run_case(load_case("bias-extension", overrides=["mesh.cell=2/3"]), out, comm)
    assert info.value.field == "out"
    assert _snapshot(out) == {"summary.json": b"{}\n"}


def test_api_load_preform_missing_file(shared_tmp, comm):
    from dolfinx_preform.mesh import load_preform

    with pytest.raises(InputError) as info:
        load_preform(shared_tmp / "missing.msh", comm)
    assert "missing.msh" in str(info.value) and "\n" not in str(info.value)


def test_the_corpus_is_large_enough():
    n = len(RUN_SET) + len(CASE_FILES) + len(API) + 2 + 3 + 5 + 2
    assert n >= 40


# --- property-based: the validation accepts exactly the documented ranges ----------------

_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(
    E=st.tuples(_finite, _finite, _finite),
    nu=st.tuples(_finite, _finite, _finite),
    G=_finite,
    capa=_finite,
    eps2=_finite,
    eps3=_finite,
    t=_finite,
)
def test_medium_parameters_accept_exactly_their_ranges(E, nu, G, capa, eps2, eps3, t):
    """Moduli > 0, ν in (-1, 0.5), capa in (0, 1], eps_stage3 < eps_stage2 < 0, t > 0."""
    from dolfinx_preform.materials.reference import TransitionMediumParameters

    kw = dict(E1=E[0], E2=E[1], E3=E[2], nu1=nu[0], nu2=nu[1], nu3=nu[2])
    kw |= dict(G=G, capa=capa, eps_stage2=eps2, eps_stage3=eps3, thickness=t)
    valid = (
        all(e > 0 for e in E)
        and all(-1 < v < 0.5 for v in nu)
        and G > 0
        and 0 < capa <= 1
        and eps3 < eps2 < 0
        and t > 0
    )
    try:
        p = TransitionMediumParameters(**kw)
    except InputError as e:
        assert not valid, f"refused a valid set: {e}"
        assert e.field in kw and "\n" not in str(e)
        assert any(w in str(e) for w in RANGE_WORDS)
        return
    assert valid, f"accepted {kw}"
    assert p.E1 == E[0] and p.eps_stage3 == eps3


@given(
    nx=st.integers(1, 60),
    ny=st.integers(1, 60),
    cell=st.floats(0.01, 2.0),
    theta=st.floats(1.0, 89.0),
    scale=st.floats(0.5, 1.5),
)
def test_checkerboard_spec_accepts_exactly_whole_cells(nx, ny, cell, theta, scale):
    """L = nx·h and W = ny·h·tan θ0 are accepted; a length off by a non-integer factor
    of the cell is refused naming ``cell`` (or ``length``/``width`` when <= 0)."""
    from dolfinx_preform.geometry import CheckerboardSpec

    hy = cell * math.tan(math.radians(theta))
    length, width = nx * cell, ny * hy
    spec = CheckerboardSpec(length, width, cell, theta)
    assert (spec.nx, spec.ny) == (nx, ny)
    assert math.isclose(spec.tow_spacing, 2 * cell * math.sin(math.radians(theta)))
    bad_length = length * scale
    ratio = bad_length / cell
    whole = abs(ratio - round(ratio)) <= 1e-6 * max(1.0, ratio)
    try:
        CheckerboardSpec(bad_length, width, cell, theta)
    except InputError as e:
        assert not whole, f"refused a whole number of cells: {e}"
        assert e.field == "cell" and "must" in str(e)
    else:
        assert whole, f"accepted L/h = {ratio}"


@given(
    every=st.integers(-5, 50),
    checkpoint=st.one_of(st.integers(-5, 50), st.floats(allow_nan=True), st.booleans()),
)
def test_output_config_integers(every, checkpoint):
    from dolfinx_preform.config import OutputConfig

    valid = every >= 1 and type(checkpoint) is int and checkpoint >= 0
    try:
        o = OutputConfig(every=every, checkpoint_every=checkpoint)
    except InputError as e:
        assert not valid
        assert e.field in ("output.every", "output.checkpoint_every")
        assert "must" in str(e) and "\n" not in str(e)
        return
    assert valid and o.checkpoint_every == checkpoint
