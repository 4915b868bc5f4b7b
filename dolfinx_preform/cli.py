"""The ``preform`` command.

``main(argv) -> int`` is the whole command line, testable in-process; ``entry`` is the
console script. Exit codes: 0 done, 1 a run that stopped early (results so far kept),
2 bad input (one line on stderr naming the field and the allowed range, no traceback,
nothing written). A case starts from its shipped case file (``demos/<case>.toml``,
see ``cases.registry``), then ``--config FILE``, then each ``--set KEY=VALUE``. A
progress bar (step, load level, Newton iterations) is drawn on a terminal unless
``--quiet``. Under MPI only rank 0 prints and writes files. Units: inch, lbf, s, psi;
angles in degrees.
"""

from __future__ import annotations

import argparse
import sys
from fractions import Fraction
from pathlib import Path

from . import __version__
from .exceptions import InputError

__all__ = ["THESIS_MESHES", "entry", "main"]

#: The thesis' two checkerboard meshes (BRIEF §4): file name -> (L, W, h) in inch.
THESIS_MESHES = {
    "bias_extension.msh": (16.0, 8.0, Fraction(1, 6)),
    "hemisphere_blank.msh": (8.0, 8.0, Fraction(1, 6)),
}


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit code 2."""

    def error(self, message):
        raise InputError(self.prog, f"{message} (the allowed arguments: {self.prog} --help)")


def _number(text: str) -> float:
    """A float from '0.25', '1/6' or '1e-3' (fractions are exact before the division)."""
    try:
        return float(Fraction(text.strip()))
    except (ValueError, ZeroDivisionError):
        return text  # the parameter check names the field and the allowed range


def _rank0():
    """(rank, comm) without importing MPI unless it is already loaded by a launcher."""
    if "mpi4py.MPI" in sys.modules or _under_mpi():
        from mpi4py import MPI

        return MPI.COMM_WORLD.rank, MPI.COMM_WORLD
    return 0, None


def _under_mpi() -> bool:
    import os

    return any(k in os.environ for k in ("PMI_RANK", "PMI_SIZE", "OMPI_COMM_WORLD_SIZE"))


def _say(rank: int, text: str = "") -> None:
    if rank == 0:
        print(text, flush=True)


def _checked_msh_path(field: str, path: str) -> Path:
    p = Path(path)
    if p.suffix != ".msh":
        raise InputError(field, f"{path!r} must be a file name ending in .msh")
    if p.is_dir():
        raise InputError(field, f"{path!r} is a directory: must be a .msh file name")
    return p


def _cmd_mesh_checkerboard(args) -> int:
    from .geometry import CheckerboardSpec, write_checkerboard_msh

    if (args.cell is None) == (args.tow_spacing is None):
        raise InputError("cell", "give exactly one of --cell H or --tow-spacing S (in)")
    if args.cell is not None:
        spec = CheckerboardSpec(args.length, args.width, args.cell, args.fiber_angle)
    else:
        spec = CheckerboardSpec.from_tow_spacing(
            args.length, args.width, args.tow_spacing, args.fiber_angle
        )
    out = _checked_msh_path("output", args.output)
    png = None
    if args.png is not None:
        png = Path(args.png)
        if png.suffix.lower() != ".png":
            raise InputError("png", f"{args.png!r} must be a file name ending in .png")
    rank, comm = _rank0()
    cb = write_checkerboard_msh(spec, out, comm=comm)
    if rank == 0:
        _report_counts(cb, out)
        if png is not None:
            from .post.plot import plot_preform

            title = (
                f"checkerboard {spec.length:g} × {spec.width:g} in, cell {spec.hx:.6g} × "
                f"{spec.hy:.6g} in, ±{spec.fiber_angle:g}°:\n"
                f"{len(cb.quads)} shells + {len(cb.tows)} trusses"
            )
            plot_preform(cb.nodes, cb.quads, cb.tows, cb.tow_family, png, title)
            _say(rank, f"picture: {png}")
    return 0


def _report_counts(cb, out: Path) -> None:
    from . import tags

    spec = cb.spec
    n_plus = int((cb.tow_family == tags.TOW_PLUS).sum())
    n_minus = int((cb.tow_family == tags.TOW_MINUS).sum())
    print(f"wrote {out}")
    print(
        f"  specimen {spec.length:g} × {spec.width:g} in, {spec.nx} × {spec.ny} cells of "
        f"{spec.hx:.6g} × {spec.hy:.6g} in, fiber angle ±{spec.fiber_angle:g}°, "
        f"tow spacing {spec.tow_spacing:.6g} in"
    )
    print(f"  shells:  {len(cb.quads)}")
    print(f"  trusses: {len(cb.tows)} (tows_plus {n_plus}, tows_minus {n_minus})")
    print(f"  nodes:   {len(cb.nodes)} ({len(cb.nodes_without_tow)} on no tow)", flush=True)


def _cmd_mesh_thesis(args) -> int:
    from .geometry import CheckerboardSpec, write_checkerboard_msh

    out_dir = Path(args.out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("out_dir", f"{args.out_dir!r} is a file: must be a directory")
    specs = {name: CheckerboardSpec(L, W, float(h)) for name, (L, W, h) in THESIS_MESHES.items()}
    rank, comm = _rank0()
    for name, spec in specs.items():
        cb = write_checkerboard_msh(spec, out_dir / name, comm=comm)
        if rank == 0:
            _report_counts(cb, out_dir / name)
    return 0


def _cmd_jamming_angle(args) -> int:
    from .geometry import jamming_angle

    j = jamming_angle(args.tow_width, args.tow_spacing, args.fiber_angle)
    rank, _ = _rank0()
    _say(
        rank,
        f"McBride-Chen initial jamming angle, w0 = {j.tow_width:g} in, s0 = {j.tow_spacing:g} in",
    )
    _say(rank, f"  full angle between tows: {j.full_angle:.2f} deg")
    _say(rank, f"  half angle (tow to load axis): {j.half_angle:.2f} deg")
    _say(rank, f"  box strains at jamming from ±{j.initial_half_angle:g} deg:")
    _say(
        rank,
        f"    log:         along load {j.log_strain_length:+.4f}, across {j.log_strain_width:+.4f}",
    )
    _say(
        rank,
        f"    engineering: along load {j.eng_strain_length:+.4f}, across {j.eng_strain_width:+.4f}",
    )
    return 0


def _cmd_run(args) -> int:
    from .cases.registry import resolve_case, run_function
    from .progress import Progress, progress_wanted

    overrides = [*(args.set or []), *([f"solver.method={args.solver}"] if args.solver else [])]
    case = resolve_case(args.case, config=args.config, overrides=overrides)
    rank, comm = _rank0()
    if comm is None:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    # a progress bar (step, load level, Newton iterations) on a terminal, rank 0 only
    end = getattr(case.loading, "max_elongation", None) or case.loading.max_penetration
    with Progress(progress_wanted(args.quiet, comm)) as bar:
        progress = bar.run_task(args.case, end)
        outcome, run_dir = run_function(case)(
            case, args.out, comm, on_step=progress, restart=args.restart
        )
    _say(rank, f"status: {outcome.status}: {outcome.reason}")
    iterations = (
        "explicit time steps"
        if case.solver.method == "explicit"
        else f"steps, {outcome.newton_iterations} Newton iterations"
    )
    _say(
        rank,
        f"{outcome.steps} {iterations}, {outcome.wall_time:.2f} s in the load loop; "
        f"results in {run_dir}",
    )
    return 0 if outcome.status == "completed" else 1


def _cmd_show_config(args) -> int:
    from .cases.registry import resolve_case
    from .config import case_to_toml

    case = resolve_case(args.case, config=args.config, overrides=args.set or [])
    rank, _ = _rank0()
    _say(rank, case_to_toml(case).rstrip())
    return 0


def _add_case_arguments(p) -> None:
    from .config import CASES

    p.add_argument("case", choices=sorted(CASES), help="the case")
    p.add_argument(
        "--config", help="a TOML case file merged over the case's shipped defaults (demos/)"
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override one key, e.g. --set loading.max_elongation=0.3 (repeatable)",
    )


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="preform",
        description="Implicit FEniCSx stamping and draping of dry woven preforms. "
        "Units: inch, lbf, s, psi; angles in degrees.",
    )
    p.add_argument("--version", action="version", version=f"dolfinx_preform {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    mesh = sub.add_parser("mesh", help="build preform meshes with gmsh")
    msub = mesh.add_subparsers(dest="builder", required=True, parser_class=_Parser)
    cb = msub.add_parser(
        "checkerboard",
        help="checkerboard preform: tows on the diagonals of every other quad",
        description="Write a checkerboard preform as a gmsh .msh file (quads for the "
        "shells, 2-node lines for the tows, physical groups shells, tows_plus, tows_minus, "
        "clamp_left, clamp_right, free_bottom, free_top, nodes_without_tow) and print the "
        "element counts. Lengths in inch; numbers may be fractions such as 1/6.",
    )
    cb.add_argument("--length", type=_number, required=True, help="L along the load axis x (in)")
    cb.add_argument("--width", type=_number, required=True, help="W across it (in)")
    cb.add_argument("--cell", type=_number, help="cell length hx along x (in); must divide L")
    cb.add_argument(
        "--tow-spacing", type=_number, help="perpendicular tow spacing s (in), instead of --cell"
    )
    cb.add_argument(
        "--fiber-angle",
        type=_number,
        default=45.0,
        help="initial half fiber angle θ0 between a tow and x (deg, in (0, 90); default 45)",
    )
    cb.add_argument("-o", "--output", required=True, help="the .msh file to write")
    cb.add_argument("--png", help="also write a picture of the preform to this PNG")
    cb.set_defaults(func=_cmd_mesh_checkerboard)

    th = msub.add_parser(
        "thesis",
        help="the thesis' two meshes (bias extension 16 × 8 in, draping blank 8 × 8 in)",
        description="Write bias_extension.msh (16 × 8 in, h = 1/6 in) and "
        "hemisphere_blank.msh (8 × 8 in, h = 1/6 in); regenerated bit for bit.",
    )
    th.add_argument("--out-dir", default="meshes", help="directory (default: meshes)")
    th.set_defaults(func=_cmd_mesh_thesis)

    ja = sub.add_parser(
        "jamming-angle",
        help="McBride-Chen initial jamming angle of a plain weave",
        description="Initial jamming angle θ_IJ (full and half, degrees) from tow width and "
        "spacing (inch, as in the thesis: the formula is not dimensionless), and the box "
        "strains of a checkerboard shell at jamming.",
    )
    ja.add_argument("--tow-width", type=_number, required=True, help="tow width w0 (in)")
    ja.add_argument("--tow-spacing", type=_number, required=True, help="tow spacing s0 (in)")
    ja.add_argument(
        "--fiber-angle",
        type=_number,
        default=45.0,
        help="initial half fiber angle for the box strains (deg, default 45)",
    )
    ja.set_defaults(func=_cmd_jamming_angle)

    run = sub.add_parser(
        "run",
        help="run a case (implicit Newton load stepping, or --solver explicit)",
        description="Run a case into --out DIR: history.csv (one row per converged step), "
        "summary.json (status completed | limit | failed, with the reason), case.toml, "
        "fields/ for ParaView and PNG plots. Exit code 0 completed, 1 stopped early "
        "(results so far kept), 2 bad input.",
    )
    _add_case_arguments(run)
    run.add_argument("--out", required=True, help="the run directory (new or empty)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--solver",
        choices=["implicit", "explicit"],
        help="implicit Newton load stepping, or the explicit central-difference reference "
        "solver (also writes energy.csv; settings in [explicit]); same as --set "
        "solver.method=...",
    )
    run.add_argument(
        "--restart",
        action="store_true",
        help="go on from the newest checkpoint in --out (same case; see "
        "output.checkpoint_every); history.csv is continued",
    )
    run.set_defaults(func=_cmd_run)

    show = sub.add_parser("show-config", help="print the resolved case as TOML")
    _add_case_arguments(show)
    show.set_defaults(func=_cmd_show_config)

    from .cli_product import add_commands

    add_commands(sub, _add_case_arguments)  # plot, study, calibrate
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    try:
        args = _parser().parse_args(argv)
        return args.func(args)
    except InputError as e:
        rank, _ = _rank0()
        if rank == 0:
            print(f"preform: error: {e}", file=sys.stderr, flush=True)
        return 2
    except TimeoutError as e:
        line = _jit_lock_message(str(e))
        if line is None:
            raise
        rank, _ = _rank0()
        if rank == 0:
            print(f"preform: error: {line}", file=sys.stderr, flush=True)
        return 1


def _jit_lock_message(text: str) -> str | None:
    """One line for FFCx's JIT time-out, or None for another time-out. FFCx marks a form
    being compiled by its empty C file in the cache and waits for the compile to finish;
    a run killed while compiling (Ctrl-C in the first minutes of a first run) leaves
    the file, and every later run that needs the form waits, then fails."""
    import re

    if "JIT compilation timed out" not in text:
        return None
    m = re.search(r"remove (\S+?\.c)\b", text)
    where = m.group(1) if m else "the stale .c file in the FFCx cache (~/.cache/fenics)"
    return (
        "the form compiler waited in vain for a form another run began to compile (a "
        f"run interrupted while compiling leaves it half done): remove {where} if no other "
        "run is compiling now, then run again"
    )


def entry() -> None:  # pragma: no cover - the console script
    sys.exit(main())
