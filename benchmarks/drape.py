"""Benchmark: the thesis hemisphere drape (issue 4), run implicitly end to end.

    .venv/bin/python benchmarks/drape.py [--cell 1/6] [--to 2.5] [--config FILE]
        [--set KEY=VALUE ...]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/drape.py

Runs the drape case (the thesis case by default, :class:`~dolfinx_preform.cases.drape.Drape`)
and reports: status and the penetration reached; steps, Newton iterations and the
split of the wall time (load loop, residual and Jacobian assembly, the rest of Newton =
linear solves); punch force at the thesis' 0.25 / 1.0 / 2.25 in and at the end; the
largest tow strain and tool penetration; the kinetic and dissipated energy shares of the
punch work; why steps were rejected (counted by reason); the wrinkling indicator; the
symmetry errors (diagonal mirrors and 180° rotation exact, x/y mirrors approximate);
the shear angle on the punch along the x axis and the diagonal through the pole against
the pin-jointed net on the sphere (:mod:`dolfinx_preform.post.shear_profile`); the draw-in of the
corners on the diagonal tows against an inextensible tow's
(:func:`~dolfinx_preform.post.theory.diagonal_tow_drawin`). Written to
benchmarks/results/drape.json (merged by key); for the pictures run
``preform run drape --out DIR``.
Units: in, lbf, lbf·in, s, degrees.
"""

from __future__ import annotations

import argparse
import contextlib
import json
from fractions import Fraction
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel's MPI preload; absent on Debian
    import dolfinx_solver  # noqa: F401
import numpy as np
from mpi4py import MPI

from dolfinx_preform.cases.drape import Drape, edge_entered_opening_at
from dolfinx_preform.config import load_case

comm = MPI.COMM_WORLD
HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "drape.json"


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cell", default="1/6")
    p.add_argument("--to", type=float, default=2.5)
    p.add_argument("--config", default=None, help="a case file (as preform run --config)")
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--budget", type=float, default=None, help="stop after this many s")
    args = p.parse_args()
    cell = float(Fraction(args.cell))
    sets = [f"mesh.cell={cell!r}", f"loading.max_penetration={args.to!r}", *args.set]
    case = load_case("drape", config=args.config, overrides=sets)
    run = Drape(case, comm)
    t_setup = run.newton.solve_time

    def progress(row, milestone, newton):
        say(
            f"step {row['step']:4d}  d = {row['penetration']:.4f} in  force "
            f"{row['punch_force']:.4g} lbf  Newton {row['newton_iterations']:2d}  "
            f"wrinkling {row['wrinkling']:.1f}°  {row['wall_time']:.1f} s"
        )

    outcome = run.run(on_step=progress, wall_budget=args.budget)
    h = outcome.history
    d = np.array([r["penetration"] for r in h])

    def at(level, key):
        i = np.flatnonzero(np.isclose(d, level))
        return float(h[i[0]][key]) if len(i) else None

    profiles = run.shear_profiles() or {}  # None unless the tows cross at 90°
    last = h[-1] if h else {}
    work = last.get("punch_work", 0.0)
    its = outcome.newton_iterations
    sys_ = run.system
    rec = {
        "cell": args.cell,
        "sets": args.set,
        # resolved: true by default on the square implicit blank since session 17 (records
        # without this key ran with it false unless their sets say otherwise)
        "impose_symmetry": case.solver.impose_symmetry,
        "config": args.config,
        # Newton on a quarter of the blank (session 18; records without this key
        # assembled the whole blank)
        "fundamental_domain": run.domain is not None,
        "ranks": comm.size,
        "shells": run.preform.counts()["shells"],
        "trusses": run.preform.counts()["trusses"],
        "status": outcome.status,
        "reason": outcome.reason,
        "reached_in": outcome.final_elongation,
        "steps": outcome.steps,
        "attempts": outcome.attempts,
        "newton_iterations": its,
        "rejected_steps": outcome.rejections,
        "snes_rebuilds_after_petsc_errors": run.newton.rebuilds,
        "wall_load_loop_s": outcome.wall_time,
        "time_per_iteration_ms": 1e3 * outcome.wall_time / max(its, 1),
        "residual_assembly_ms_per_call": 1e3
        * sys_.timers["residual"]
        / max(sys_.counts["residual"], 1),
        "jacobian_assembly_ms_per_call": 1e3
        * sys_.timers["jacobian"]
        / max(sys_.counts["jacobian"], 1),
        "newton_other_s (linear solves)": run.newton.solve_time
        - t_setup
        - sys_.timers["residual"]
        - sys_.timers["jacobian"],
        "punch_force_lbf": {f"{lv:g}": at(lv, "punch_force") for lv in (0.25, 1.0, 2.25, 2.5)},
        "final": {k: last.get(k) for k in last},
        "max_tow_strain": max((r["max_tow_strain"] for r in h), default=None),
        "max_tool_penetration_in": max((r["max_tool_penetration"] for r in h), default=None),
        "kinetic_energy_share_final": last.get("kinetic_energy", 0) / work if work else None,
        "dissipated_energy_share_final": last.get("dissipated_energy", 0) / work if work else None,
        "max_wrinkling_deg": max((r["wrinkling"] for r in h), default=None),
        # the indicator over the free blank only (Drape.wrinkling_field); records without
        # this key counted the shells folded over the plates' edge as well
        "wrinkling_indicator": "free blank",
        "bending_energy_share_final": run.bending_energy() / work if work else None,
        "holder_margin_in": run.holder_margin(),
        "edge_entered_opening_at_in": edge_entered_opening_at(h),
        "drawin_corner_tow_in": last.get("drawin_corner_tow"),
        "drawin_corner_tow_kinematic_in": run.kinematic_corner_drawin(outcome.final_elongation)
        if outcome.final_elongation > 0
        else None,
        "symmetry_errors": run.symmetry_errors(),
        # the final state's shear on the punch along the blank's x axis (records before
        # session 23 have only this one) and diagonal, against the pin-jointed net
        **{
            f"{line}_shear_vs_pin_jointed_net": [
                {"r_in": float(a), "shear_deg": float(b), "pin_jointed_deg": float(c)}
                for a, b, c in zip(p["r"], p["shear"], p["pin_jointed"], strict=True)
            ]
            for line, p in profiles.items()
        },
    }
    say(json.dumps({k: v for k, v in rec.items() if not k.endswith("_net")}, indent=1))
    if comm.rank == 0:
        data = json.loads(OUT.read_text()) if OUT.exists() else {}
        config = f" config={args.config}" if args.config else ""
        key = f"cell={args.cell} to={args.to:g} np={comm.size}{config} {' '.join(args.set)}"
        key = key.strip()
        given = case.solver.model_fields_set  # by --set or the case file
        if case.solver.impose_symmetry and "impose_symmetry" not in given:
            key += " (symmetry imposed by default)"  # not the free run of an older record
        if run.domain is not None and "fundamental_domain" not in given:
            key += " (quarter blank)"  # not an older record's whole-blank assembly
        data[key] = rec
        OUT.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main()
