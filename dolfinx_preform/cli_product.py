"""The ``preform plot``, ``preform study`` and ``preform calibrate`` commands.

Added to the parser of :mod:`dolfinx_preform.cli` by :func:`add_commands`. Exit codes as
everywhere: 0 done, 1 stopped early (a member or the fit did not complete; results so far
kept), 2 bad input (one line naming the field). Under MPI only rank 0 prints. Units:
inch, lbf, s, psi; angles in degrees.
"""

from __future__ import annotations

__all__ = ["add_commands"]


def _rank_comm():
    from mpi4py import MPI

    return MPI.COMM_WORLD.rank, MPI.COMM_WORLD


def _say(rank: int, text: str = "") -> None:
    if rank == 0:
        print(text, flush=True)


def _cmd_plot(args) -> int:
    from .post.replot import replot
    from .results import _on_rank0

    rank, comm = _rank_comm()
    written = _on_rank0(comm, lambda: replot(args.run_dir, args.out))
    for p in written:
        _say(rank, f"wrote {p}")
    for note in written.notes:
        _say(rank, f"note: {note}")
    return 0


def _cmd_study(args) -> int:
    from .study import Study

    rank, comm = _rank_comm()
    study = Study.from_toml(args.study)
    _say(
        rank, f"study of {study.definition.case}: {len(study)} members over {', '.join(study.keys)}"
    )
    result = study.run(args.out, comm, progress=not args.quiet)
    for m in result.members:
        settings = ", ".join(f"{k} = {v}" for k, v in m["settings"].items())
        fe = m["final_elongation"]
        ff = m["final_force"]
        reuse = " (reused)" if m["id"] in result.reused else ""
        _say(
            rank,
            f"  {m['id']}  {settings}: {m['status']} at {100 * (fe or 0):.2f} % elongation, "
            f"force {ff if ff is None else f'{ff:.4g}'} lbf{reuse}",
        )
    _say(rank, f"table: {result.table_path}; plot: {result.plot_path}")
    return 0 if result.completed else 1


def _cmd_calibrate(args) -> int:
    from .calibration import calibrate
    from .config import parse_set

    rank, comm = _rank_comm()
    start = {}
    for item in args.start or []:
        keys, value = parse_set(item)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _input("--start", f"{item!r}: the value must be a number")
        start[".".join(keys)] = float(value)
    result = calibrate(
        args.curve,
        args.fit,
        args.out,
        case=args.case,
        config=args.config,
        settings=args.set or [],
        start=start,
        max_evaluations=args.max_evaluations,
        tolerance=args.tolerance,
        comm=comm,
        progress=not args.quiet,
    )
    rep = result.report
    _say(rank, f"fit: {rep['message']} ({rep['evaluations']} model runs)")
    for k, p in rep["parameters"].items():
        se = p["standard_error"]
        se_text = "" if se is None else f" ± {se:.3g}"
        _say(
            rank,
            f"  {k} = {p['fit']:.6g}{se_text} (start {p['start']:.6g}; sensitivity "
            f"{p['sensitivity']:.3g} of the peak force per unit relative change)",
        )
    r = rep["residual"]
    _say(
        rank,
        f"  residual: RMS {r['rms_lbf']:.4g} lbf, RMS relative error "
        f"{100 * r['rms_relative']:.3g} %, largest {r['max_abs_lbf']:.4g} lbf"
        + (f"; {r['points_not_reached']} points not reached" if r["points_not_reached"] else ""),
    )
    _say(rank, f"report, plot and fitted case in {result.directory}")
    return 0 if result.success else 1


def _input(field: str, message: str):
    from .exceptions import InputError

    return InputError(field, message)


def add_commands(sub, add_case_arguments) -> None:
    """Add ``plot``, ``study`` and ``calibrate`` to the subparsers ``sub``;
    ``add_case_arguments(parser)`` adds CASE, --config and --set."""
    plot = sub.add_parser(
        "plot",
        help="re-draw the plots of a finished or stopped run (or a study)",
        description="Re-draw the pictures of a run directory from its files. A "
        "bias-extension run: force.png, center_angle.png (with the pin-jointed theory and "
        "the jamming thresholds) and deformed_final.png from history.csv, case.toml, "
        "summary.json and final_state.npz. A drape run: curves.png, drape.png, "
        "shear_map.png, wrinkling_map.png and shear_profile.png from history.csv, "
        "levels.npz (a killed run's newest checkpoint) and shear_profile.csv. A study "
        "directory gets study.png. Works on a run that stopped early or was killed.",
    )
    plot.add_argument("run_dir", help="a run or study directory")
    plot.add_argument("--out", help="write the pictures here (default: RUN_DIR)")
    plot.set_defaults(func=_cmd_plot)

    study = sub.add_parser(
        "study",
        help="run a load-step study: sweep case parameters, one run per member",
        description="Run the study defined in STUDY.toml (case, optional config file, "
        "mode grid | zip, [set] base settings, [parameters] dotted key = [values]) into "
        "--out DIR: members/mNNN/ run directories, study.csv (member, parameters, status, "
        "history columns), study.json, study.png. Re-running into the same DIR resumes: "
        "finished members are not recomputed. Exit code 0 all completed, 1 a member "
        "stopped early, 2 bad input.",
    )
    study.add_argument("study", help="the study TOML file")
    study.add_argument("--out", required=True, help="the study directory (new, or to resume)")
    study.add_argument("--quiet", action="store_true", help="no progress bar")
    study.set_defaults(func=_cmd_study)

    cal = sub.add_parser(
        "calibrate",
        help="fit case parameters to a measured force-elongation curve (least squares)",
        description="Fit the --fit parameters (dotted keys, e.g. medium.E1) of CASE to the "
        "curve in --curve CSV (columns elongation as a fraction of L, force in lbf) by "
        "bounded least squares (scipy.optimize.least_squares; bounds from the case "
        "schema). Writes calibration.json (fit, residual, RMS relative error, parameters "
        "with sensitivity and standard error), calibration.png, fitted_case.toml and "
        "fitted_history.csv into --out DIR. Exit code 0 converged, 1 not converged "
        "(budget spent) or points not reached, 2 bad input.",
    )
    add_case_arguments(cal)
    cal.add_argument("--curve", required=True, help="measured CSV: elongation, force")
    cal.add_argument(
        "--fit", action="append", required=True, metavar="KEY", help="a parameter to fit"
    )
    cal.add_argument(
        "--start", action="append", metavar="KEY=VALUE", help="start value (default: the case's)"
    )
    cal.add_argument(
        "--max-evaluations",
        type=int,
        default=40,
        help="budget of model runs outside the finite-difference Jacobian (default 40)",
    )
    cal.add_argument(
        "--tolerance",
        type=float,
        default=1e-8,
        help="stop when the cost, the parameters (relative) or the gradient change less "
        "(scipy's ftol, xtol, gtol; default 1e-8)",
    )
    cal.add_argument("--out", required=True, help="the output directory (new or empty)")
    cal.add_argument("--quiet", action="store_true", help="no progress bar")
    cal.set_defaults(func=_cmd_calibrate)
