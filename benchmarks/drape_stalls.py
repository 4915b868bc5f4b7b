"""Benchmark: where the drape's failed Newton attempts are stuck (issue 4's speed).

    .venv/bin/python benchmarks/drape_stalls.py [--cell 1/6] [--to 2.5] [--set KEY=VALUE ...]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/drape_stalls.py ...

Runs the drape case (the thesis case by default; pass the README's thesis command's
``--set`` keys to diagnose it) and, after every attempt Newton gives up on (stalled,
diverged or out of iterations), takes the full residual F at its last iterate and finds
the nodes with the largest |F| (lbf). Each of the 8 largest is put in one class by where
it is at that moment: ``punch`` (within 0.02 in of the punch's surface), ``plate``
(within 0.02 in of a holder plate: the blank between the plates and over their rounded
edge), or ``free`` (neither: the flank between the punch and the plates, where the
wrinkles form). Reports the counts of the classes (of the largest node, and of all 8),
the attempts' load levels, and the plan radius of the largest node from the punch axis,
per quarter of the travel. Written to benchmarks/results/drape_stalls.json (merged by
the key of the ``--set`` list). Units: in, lbf.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
from fractions import Fraction
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel's MPI preload; absent on Debian
    import dolfinx_solver  # noqa: F401
import numpy as np
from mpi4py import MPI

from dolfinx_preform.cases.drape import Drape
from dolfinx_preform.config import load_case

comm = MPI.COMM_WORLD
HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "drape_stalls.json"
TOUCH = 0.02  # in: a node this close to a tool's surface is on it
TOP = 8
CLASSES = ("punch", "plate", "free")


def classify(run, x: np.ndarray) -> list[str]:
    """``punch``, ``plate`` or ``free`` for each current position in ``x`` (n × 3)."""
    load = run._load
    on_punch = np.abs(run.punch.distance(x, load)) < TOUCH
    on_plate = np.zeros(len(x), bool)
    for plate in run.plates:
        on_plate |= np.abs(plate.distance(x, load)) < TOUCH
    pairs = zip(on_punch, on_plate, strict=True)
    return ["punch" if p else "plate" if q else "free" for p, q in pairs]


def largest_residuals(run, x) -> list[tuple[float, list[float]]]:
    """The TOP nodes with the largest |F| over all ranks at the displacement ``x`` (the
    attempt's last iterate; F is the residual SNES last evaluated, at x): (|F|, position).
    With a reduction F is the full residual the reduced one was made of; without, SNES's
    own function vector (the system's ``F`` is not the one SNES fills)."""
    newton, V = run.newton, run.system.Vs
    F = newton._Ffull if newton.reduction is not None else newton.snes.getFunction()[0]
    n = V.dofmap.index_map.size_local
    X = V.tabulate_dof_coordinates()[:n]
    f = np.linalg.norm(F.array_r[: 3 * n].reshape(-1, 3), axis=1)
    u = x.array_r[: 3 * n].reshape(-1, 3)
    idx = np.argsort(f)[::-1][:TOP]
    mine = [(float(f[i]), (X[i] + u[i]).tolist()) for i in idx]
    everyone = [e for part in comm.allgather(mine) for e in part]
    return sorted(everyone, key=lambda e: -e[0])[:TOP]


def _largest_node_counts(failed) -> dict[str, int]:
    """How many of the failed attempts have their largest residual in each class."""
    return {c: sum(f.get("classes", [None])[0] == c for f in failed) for c in CLASSES}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cell", default="1/6")
    p.add_argument("--to", type=float, default=2.5)
    p.add_argument("--set", action="append", default=[])
    args = p.parse_args()
    cell = float(Fraction(args.cell))
    sets = [f"mesh.cell={cell!r}", f"loading.max_penetration={args.to!r}", *args.set]
    run = Drape(load_case("drape", overrides=sets), comm)
    centre = np.asarray(run.punch.center[:2], float)
    failed, last = [], {"level": 0.0}
    solve = run.newton.solve

    def watched(x):
        result = solve(x)
        if result.converged:
            return result
        entry = {
            "after_level_in": last["level"],
            "reason": result.reason,
            "iterations": result.iterations,
        }
        # a PETSc error replaces the SNES (NewtonSolver._replace_snes): no residual left
        if not result.reason.startswith("PETSc error"):
            top = largest_residuals(run, x)
            pos = np.array([t[1] for t in top])
            entry |= {
                "classes": classify(run, pos),
                "residual_lbf": [t[0] for t in top],
                "plan_radius_in": np.linalg.norm(pos[:, :2] - centre, axis=1).tolist(),
                "z_in": pos[:, 2].tolist(),
            }
        failed.append(entry)
        return result

    run.newton.solve = watched

    def progress(row, milestone, newton):
        last["level"] = float(row["penetration"])

    outcome = run.run(on_step=progress)
    quarters = np.linspace(0.0, args.to, 5)
    per_quarter = []
    for a, b in itertools.pairwise(quarters):
        q = [f for f in failed if a <= f["after_level_in"] < b]
        radii = [f["plan_radius_in"][0] for f in q if "classes" in f]
        per_quarter.append(
            {
                "from_in": float(a),
                "to_in": float(b),
                "failed_attempts": len(q),
                "largest_node": _largest_node_counts(q),
                "median_plan_radius_in": float(np.median(radii)) if radii else None,
            }
        )
    rec = {
        "cell": args.cell,
        "sets": args.set,
        "ranks": comm.size,
        "status": outcome.status,
        "reached_in": outcome.final_elongation,
        "steps": outcome.steps,
        "attempts": outcome.attempts,
        "newton_iterations": outcome.newton_iterations,
        "failed_attempts": len(failed),
        "largest_node": _largest_node_counts(failed),
        "all_top_nodes": {c: sum(f.get("classes", []).count(c) for f in failed) for c in CLASSES},
        "per_quarter": per_quarter,
        "attempts_failed": failed,
        "units": "in, lbf",
    }
    if comm.rank == 0:
        print(json.dumps({k: v for k, v in rec.items() if k != "attempts_failed"}, indent=1))
        data = json.loads(OUT.read_text()) if OUT.exists() else {}
        key = " ".join([f"cell={args.cell}", f"to={args.to}", *args.set, f"np={comm.size}"])
        if run.case.solver.impose_symmetry and not any("impose_symmetry" in s for s in args.set):
            key += " (symmetry imposed by default)"  # free in records before session 17
        data[key] = rec
        OUT.write_text(json.dumps(data, indent=1) + "\n")
        print(f"written to {OUT}")


if __name__ == "__main__":
    main()
