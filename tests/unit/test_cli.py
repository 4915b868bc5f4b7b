"""The ``preform`` command line: mesh and jamming-angle, good and bad inputs."""

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from dolfinx_preform.cli import main

from ..conftest import serial_only


def _run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_mesh_checkerboard_prints_counts(shared_tmp, capsys, comm):
    msh, png = shared_tmp / "b.msh", shared_tmp / "b.png"
    rc, out, _ = _run(
        ["mesh", "checkerboard", "--length", "16", "--width", "8", "--cell", "1/6",
         "-o", str(msh), "--png", str(png)],
        capsys,
    )  # fmt: skip
    assert rc == 0
    comm.barrier()
    assert msh.is_file() and png.is_file()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if comm.rank == 0:
        assert "shells:  4608" in out
        assert "trusses: 4608 (tows_plus 2304, tows_minus 2304)" in out
        assert "nodes:   4753 (2 on no tow)" in out
    else:
        assert out == ""


def test_mesh_by_tow_spacing_and_angle(shared_tmp, capsys, comm):
    # θ0 = 30°, hx = 0.25: hy = 0.25 tan 30° = 0.144338 in; 6 rows -> W = 0.866025 in;
    # spacing s = 2 hx sin θ0 = 0.25 in.
    rc, out, _ = _run(
        ["mesh", "checkerboard", "--length", "2", "--width", "0.8660254037844386",
         "--tow-spacing", "0.25", "--fiber-angle", "30", "-o", str(shared_tmp / "t.msh")],
        capsys,
    )  # fmt: skip
    assert rc == 0
    if comm.rank == 0:
        assert "8 × 6 cells" in out and "tow spacing 0.25 in" in out


def test_jamming_angle(capsys, comm):
    rc, out, _ = _run(["jamming-angle", "--tow-width", "0.21", "--tow-spacing", "0.25"], capsys)
    assert rc == 0
    if comm.rank == 0:
        # 59.16° full (issue 2, BRIEF §3); half 29.58°; ln(sin 29.58°/sin 45°) = -0.3594
        assert "full angle between tows: 59.16 deg" in out
        assert "half angle (tow to load axis): 29.58 deg" in out
        assert "across -0.3594" in out


BAD = [
    (["mesh", "checkerboard", "--length", "-16", "--width", "8", "--cell", "1/6"], "length"),
    (["mesh", "checkerboard", "--length", "0", "--width", "8", "--cell", "1/6"], "length"),
    (["mesh", "checkerboard", "--length", "abc", "--width", "8", "--cell", "1/6"], "length"),
    (["mesh", "checkerboard", "--length", "16", "--width", "inf", "--cell", "1/6"], "width"),
    (["mesh", "checkerboard", "--length", "16", "--width", "8", "--cell", "0.17"], "cell"),
    (["mesh", "checkerboard", "--length", "16", "--width", "8", "--cell", "-1"], "cell"),
    (["mesh", "checkerboard", "--length", "16", "--width", "8", "--cell", "1/0"], "cell"),
    (["mesh", "checkerboard", "--length", "16", "--width", "8"], "cell"),
    (
        [
            "mesh",
            "checkerboard",
            "--length",
            "16",
            "--width",
            "8",
            "--cell",
            "1/6",
            "--tow-spacing",
            "0.2",
        ],
        "cell",
    ),
    (
        [
            "mesh",
            "checkerboard",
            "--length",
            "16",
            "--width",
            "8",
            "--cell",
            "1/6",
            "--fiber-angle",
            "90",
        ],
        "fiber_angle",
    ),
    (
        [
            "mesh",
            "checkerboard",
            "--length",
            "16",
            "--width",
            "8",
            "--cell",
            "1/6",
            "--fiber-angle",
            "30",
        ],
        "cell",
    ),  # 8 in is not a whole number of cell heights 1/6 tan 30°
    (["mesh", "checkerboard", "--width", "8", "--cell", "1/6"], "preform mesh checkerboard"),
    (
        ["mesh", "checkerboard", "--length", "16", "--width", "8", "--cell", "1/6", "--frob"],
        "preform",
    ),
    (["jamming-angle", "--tow-width", "0.3", "--tow-spacing", "0.25"], "tow_width"),
    (["jamming-angle", "--tow-width", "-0.1", "--tow-spacing", "0.25"], "tow_width"),
    (["jamming-angle", "--tow-width", "0.21", "--tow-spacing", "0"], "tow_spacing"),
    (["jamming-angle", "--tow-width", "0.21"], "preform jamming-angle"),
    (["frobnicate"], "preform"),
]


@pytest.mark.parametrize(("argv", "field"), BAD)
def test_bad_input_is_one_line_exit_2_nothing_written(argv, field, shared_tmp, capsys, comm):
    out_dir = shared_tmp / "out"
    if argv[:2] == ["mesh", "checkerboard"]:
        argv = [*argv, "-o", str(out_dir / "x.msh"), "--png", str(out_dir / "x.png")]
    rc, _, err = _run(argv, capsys)
    assert rc == 2
    comm.barrier()
    assert not out_dir.exists()
    if comm.rank == 0:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(f"preform: error: {field}"), lines[0]
    else:
        assert err == ""


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["-o", "{d}/x.txt"], "output"),
        (["-o", "{d}"], "output"),
        (["-o", "{d}/x.msh", "--png", "{d}/x.jpg"], "png"),
    ],
)
def test_bad_output_names(argv, field, shared_tmp, capsys, comm):
    base = ["mesh", "checkerboard", "--length", "2", "--width", "1", "--cell", "0.5"]
    rc, _, err = _run(base + [a.format(d=shared_tmp) for a in argv], capsys)
    assert rc == 2
    comm.barrier()
    assert list(shared_tmp.iterdir()) == []
    if comm.rank == 0:
        assert err.startswith(f"preform: error: {field}: ")


@serial_only()
def test_console_script_bad_input_has_no_traceback(tmp_path):
    exe = Path(sys.executable).with_name("preform")
    if not exe.exists():
        pytest.skip("console script not installed (run scripts/setup.sh)")
    r = subprocess.run(
        [str(exe), "jamming-angle", "--tow-width", "0.3", "--tow-spacing", "0.25"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr.splitlines() == [
        "preform: error: tow_width: 0.3 in is wider than the tow spacing 0.25 in: "
        "must be in (0, 0.25] in"
    ]
    r = subprocess.run([str(exe), "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "mesh" in r.stdout and "jamming-angle" in r.stdout


@serial_only()
def test_a_form_left_half_compiled_by_a_killed_run_is_one_line_exit_1(
    tmp_path, monkeypatch, capsys
):
    """FFCx marks a form being compiled by its empty C file in the cache; a run killed
    while compiling leaves it, and the next run that needs the form times out (a CI
    run here did, after an earlier one was killed). The command says so in one line,
    naming the file, with exit 1; another time-out is not hidden. The error is FFCx's
    own, raised by its cache lookup on a stale file (1 s time-out)."""
    from ffcx.codegeneration.jit import get_cached_module

    import dolfinx_preform.cli as cli

    (tmp_path / "libffcx_forms_stale.c").touch()
    try:
        get_cached_module("libffcx_forms_stale", [], tmp_path, 1)
    except TimeoutError as e:
        ffcx_error = e

    def parser_raising(error):
        def run(_args):
            raise error

        return lambda: SimpleNamespace(parse_args=lambda _argv: SimpleNamespace(func=run))

    monkeypatch.setattr(cli, "_parser", parser_raising(ffcx_error))
    rc, _, err = _run(["run", "drape"], capsys)
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("preform: error: the form compiler waited in vain")
    assert str(tmp_path / "libffcx_forms_stale.c") in lines[0]
    monkeypatch.setattr(cli, "_parser", parser_raising(TimeoutError("a socket")))
    with pytest.raises(TimeoutError, match="a socket"):
        main(["run", "drape"])
