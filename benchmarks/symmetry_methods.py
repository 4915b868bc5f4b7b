"""Benchmark: the cost of a Newton iteration with the symmetry eliminated, tied, or free.

    .venv/bin/python benchmarks/symmetry_methods.py [--cell 0.1667] [--to 0.3]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/symmetry_methods.py

The README's thesis set-up (clamped holder 0.05 psi, friction 0.3, tows in compression,
D = 3.4e-6 lbf·in, stall test 4) to ``--to`` in of punch travel, three ways:
``solver.impose_symmetry`` with ``symmetry_method = "eliminate"`` (Newton on u = S ũ),
with ``"penalty"`` (stiff ties on the full system), and without (free). Per run: steps,
Newton iterations, Jacobians, wall time of the load loop, and per iteration the
residual, the Jacobian and the rest of Newton (the linear solve: SNES time less the
assembly callbacks), in ms; the punch force at the end and the largest nodal
displacement difference against the eliminated run (in). Results merge into
``benchmarks/results/symmetry_methods.json`` by rank count. Units: in, lbf, s, ms.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
from mpi4py import MPI

from dolfinx_preform.cases.drape import Drape
from dolfinx_preform.config import load_case

OUT = Path(__file__).resolve().parent / "results" / "symmetry_methods.json"
SETUP = [
    "medium.bending_stiffness=3.4e-6",
    "tools.friction=0.3",
    "tools.holder_pressure=0.05",
    "tows.compression_ratio=1",
    "solver.stall_iterations=4",
    "output.fields=false",
    "output.plots=false",
    "output.checkpoint_every=0",
]
METHODS = {
    "eliminate": ["solver.impose_symmetry=true", "solver.symmetry_method=eliminate"],
    "penalty": ["solver.impose_symmetry=true", "solver.symmetry_method=penalty"],
    "free": ["solver.impose_symmetry=false"],
}


def measure(cell: float, to: float, extra: list[str], comm) -> tuple[dict, np.ndarray, np.ndarray]:
    sets = [*SETUP, f"mesh.cell={cell}", f"loading.max_penetration={to}", *extra]
    run = Drape(load_case("drape", overrides=sets), comm)
    t0 = time.perf_counter()
    out = run.run()
    wall = time.perf_counter() - t0
    sys_ = run.system
    its = sum(r["newton_iterations"] for r in out.history)
    jac, res = sys_.counts["jacobian"], sys_.counts["residual"]
    t_res, t_jac = sys_.timers["residual"], sys_.timers["jacobian"]
    t_lin = run.newton.solve_time - t_res - t_jac
    X, u = run.gathered_nodes()
    row = {
        "status": out.status,
        "steps": out.steps,
        "attempts": out.attempts,
        "newton_iterations": its,
        "jacobians": jac,
        "wall_s": round(wall, 2),
        "ms_per_jacobian": {
            "residual": round(1e3 * t_res / max(res, 1), 1),
            "jacobian": round(1e3 * t_jac / max(jac, 1), 1),
            "linear_solve_and_rest": round(1e3 * t_lin / max(jac, 1), 1),
            "total": round(1e3 * wall / max(jac, 1), 1),
        },
        "final_punch_force_lbf": out.history[-1]["punch_force"],
        "unknowns": sys_.u.x.petsc_vec.getSize(),
        "reduced_unknowns": None if run.reduction is None else run.reduction.n_reduced,
    }
    return row, X, u


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cell", type=float, default=1 / 6, help="checkerboard cell, in")
    ap.add_argument("--to", type=float, default=0.3, help="punch travel, in")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    rows, ref = {}, None
    for name, extra in METHODS.items():
        row, X, u = measure(args.cell, args.to, extra, comm)
        order = np.lexsort((X[:, 1], X[:, 0]))  # node order independent of the ranks
        u = u[order]
        if ref is None:
            ref = u
        row["max_displacement_difference_in"] = float(np.abs(u - ref).max())
        rows[name] = row
        if comm.rank == 0:
            print(name, json.dumps(row))
    if comm.rank == 0:
        results = json.loads(OUT.read_text()) if OUT.exists() else {}
        results[f"cell {args.cell:.4g} in, to {args.to} in, {comm.size} rank(s)"] = {
            "machine": f"{platform.node()}: shared 2-core machine (wall times are upper bounds)",
            "setup": SETUP,
            "runs": rows,
        }
        OUT.write_text(json.dumps(results, indent=1) + "\n")
        print("wrote", OUT)


if __name__ == "__main__":
    main()
