"""Benchmark: does the clamped drape's answer depend on the load step? (issue 4, friction)

    .venv/bin/python benchmarks/friction_steps.py [--cell 1/2] [--to 1.5] [--set KEY=VALUE ...]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/friction_steps.py

The clamped drape of the README (holder pressure 0.05 psi, friction 0.3, tows in
compression, the thesis shells' bending stiffness, stall test 4, symmetry imposed) is run
to ``--to`` with ``loading.max_step`` (in) 0.1 (the default), 0.02, 0.005 and 0.0025 (the
last two also as the initial step), and reports, per run: steps, Newton iterations, wall
time, the punch force (lbf) at 0.25 / 0.5 / 0.75 / 1.0 / 1.25 / 1.5 in, the kinetic and
dissipated energy at the end, and each force's spread over the runs (largest relative
difference to the finest run).

Why: the friction on the tools was regularised on the step's slip with a fixed length,
w/√(|w|² + ε²); as the steps shrink a sliding node's slip per step falls below ε and its
friction with it, so the answer followed the step size (measured with ε = 1e-3 in at cell
1/2 in: the force at 1.0 in fell from 0.145 to 0.071 lbf between max_step 0.1 and
0.0025 in). Session 8 regularised it on the slip *rate* (``tools.friction_law =
"slip_rate"``, ``tools.slip_rate_regularisation`` in/s), which does not depend on the
step but creeps below v_ε; session 9's default ``"stick_slip"`` sticks elastically up to
``tools.stick_length`` (in) and slides at the full coefficient beyond, carrying the
elastic slip from step to step. The JSON holds all three laws' records.

``--set`` adds case overrides to every run (e.g. ``tools.friction_law=slip_rate``).
Results merge into benchmarks/results/friction_steps.json, keyed by cell, travel, ranks
and sets. Units: in, lbf, s, lbf·in.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from fractions import Fraction
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel's MPI preload; absent on Debian
    import dolfinx_solver  # noqa: F401
import numpy as np
from mpi4py import MPI

from dolfinx_preform.cases.drape import Drape
from dolfinx_preform.config import load_case

comm = MPI.COMM_WORLD
OUT = Path(__file__).resolve().parent / "results" / "friction_steps.json"
CLAMPED = [
    "medium.bending_stiffness=3.4e-6",
    "tools.friction=0.3",
    "tools.holder_pressure=0.05",
    "tows.compression_ratio=1",
    "solver.stall_iterations=4",
    "solver.impose_symmetry=true",
    "output.fields=false",
    "output.plots=false",
    "output.checkpoint_every=0",
]
STEPS = {  # name: extra sets
    "max_step 0.1": [],
    "max_step 0.02": ["loading.max_step=0.02"],
    "max_step 0.005": ["loading.max_step=0.005", "loading.initial_step=0.005"],
    "max_step 0.0025": ["loading.max_step=0.0025", "loading.initial_step=0.0025"],
}
LEVELS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5)


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cell", default="1/2")
    p.add_argument("--to", type=float, default=1.5)
    p.add_argument("--set", action="append", default=[])
    args = p.parse_args()
    cell = float(Fraction(args.cell))
    runs = {}
    for name, extra in STEPS.items():
        sets = [f"mesh.cell={cell!r}", f"loading.max_penetration={args.to!r}"]
        case = load_case("drape", overrides=[*sets, *CLAMPED, *extra, *args.set])
        run = Drape(case, comm)
        t0 = time.perf_counter()
        out = run.run()
        wall = time.perf_counter() - t0
        h = out.history
        d = np.array([r["penetration"] for r in h])
        f = np.array([r["punch_force"] for r in h])
        runs[name] = {
            "status": out.status,
            "reason": out.reason,
            "reached_in": float(d[-1]) if len(d) else 0.0,
            "steps": out.steps,
            "newton_iterations": out.newton_iterations,
            "wall_s": wall,
            "punch_force_lbf": {
                f"{lv:g}": float(np.interp(lv, d, f)) for lv in LEVELS if len(d) and lv <= d[-1]
            },
            "kinetic_energy_final": h[-1]["kinetic_energy"] if h else None,
            "dissipated_energy_final": h[-1]["dissipated_energy"] if h else None,
            "punch_work_final": h[-1]["punch_work"] if h else None,
        }
        say(f"{name}: {json.dumps(runs[name])}")
    finest = runs[list(STEPS)[-1]]["punch_force_lbf"]
    spread = {}
    for lv, ref in finest.items():
        vals = [r["punch_force_lbf"][lv] for r in runs.values() if lv in r["punch_force_lbf"]]
        spread[lv] = max(abs(v - ref) for v in vals) / abs(ref)
    rec = {
        "cell": args.cell,
        "to": args.to,
        "ranks": comm.size,
        "sets": [*CLAMPED, *args.set],
        "runs": runs,
        "force_spread_vs_finest": spread,
        "units": "in, lbf, s, lbf·in",
    }
    say("spread of the punch force over the step sizes (relative to the finest):", spread)
    if comm.rank == 0:
        data = json.loads(OUT.read_text()) if OUT.exists() else {}
        data[f"cell={args.cell} to={args.to:g} np={comm.size} {' '.join(args.set)}".strip()] = rec
        OUT.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main()
