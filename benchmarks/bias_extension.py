"""Benchmark: the thesis bias-extension case, implicit.

    .venv/bin/python benchmarks/bias_extension.py [--cell 1/6] [--study]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/bias_extension.py

Runs the case once to compile the forms (FFCx JIT, cached on disk), then times the whole
load loop (to the model's kinematic limit or 25 %) and splits a Newton iteration into
residual assembly, Jacobian assembly (membrane + Pᵀ J_t P + Dirichlet rows) and the
linear solve (the rest of the time inside SNES: MUMPS factorisation and solve). It also
counts Newton iterations with the mixed-integration-point tow tangent against the exact
tangent. ``--study`` adds the numerical-parameter study: force and centre angle at the
output levels for several maximum step sizes and quadrature-point area-ratio thresholds.

Results are printed and written to ``benchmarks/results/bias_extension[_npN].json``.
Units: s, lbf, degrees.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from fractions import Fraction
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
import numpy as np
from mpi4py import MPI

from dolfinx_preform.cases.bias_extension import BiasExtension
from dolfinx_preform.config import load_case

comm = MPI.COMM_WORLD


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def run(sets):
    case = load_case("bias-extension", overrides=[f"{k}={v}" for k, v in sets.items()])
    t = time.perf_counter()
    b = BiasExtension(case, comm)
    setup = time.perf_counter() - t
    out = b.run()
    s = b.system
    its = max(out.newton_iterations, 1)
    newton = b.newton.solve_time
    res, jac = s.timers["residual"], s.timers["jacobian"]
    return {
        "status": out.status,
        "final_elongation": out.final_elongation,
        "steps": out.steps,
        "attempts": out.attempts,
        "newton_iterations": out.newton_iterations,
        "iterations_per_step": out.newton_iterations / max(out.steps, 1),
        "setup_s": setup,
        "load_loop_s": out.wall_time,
        "newton_s": newton,
        "per_iteration_ms": {
            "total": 1e3 * newton / its,
            "residual_assembly": 1e3 * res / its,
            "jacobian_assembly": 1e3 * jac / its,
            "linear_solve": 1e3 * (newton - res - jac) / its,
        },
        "outside_newton_s": out.wall_time - newton,
        "history": out.history,
    }


def at_levels(history, levels):
    e = np.array([h["elongation"] for h in history])
    rows = {}
    for lev in levels:
        k = np.flatnonzero(np.isclose(e, lev, atol=1e-12))
        if k.size:
            h = history[k[0]]
            rows[lev] = (h["force"], h["center_half_angle"])
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cell", default="1/6")
    ap.add_argument("--study", action="store_true")
    args = ap.parse_args()
    cell = float(Fraction(args.cell))
    base = {"mesh.cell": repr(cell)}
    say(f"bias extension 16 x 8 in, cell {args.cell} in, {comm.size} rank(s)")
    run(base | {"loading.max_elongation": 0.02, "loading.output_levels": "[]"})  # JIT warm-up
    main_run = run(base)
    r = main_run
    say(
        f"status {r['status']} at {100 * r['final_elongation']:.2f} %: {r['steps']} steps, "
        f"{r['attempts']} attempts, {r['newton_iterations']} Newton iterations "
        f"({r['iterations_per_step']:.1f} per step)"
    )
    say(f"load loop {r['load_loop_s']:.2f} s (setup {r['setup_s']:.2f} s, after JIT)")
    p = r["per_iteration_ms"]
    say(
        f"per Newton iteration: {p['total']:.1f} ms = residual {p['residual_assembly']:.1f} + "
        f"Jacobian {p['jacobian_assembly']:.1f} + linear solve {p['linear_solve']:.1f} ms"
    )
    exact = run(base | {"solver.mip": "false"})
    say(
        f"exact tangent (no MIP): {exact['status']} at {100 * exact['final_elongation']:.2f} %, "
        f"{exact['newton_iterations']} iterations ({exact['iterations_per_step']:.1f} per step), "
        f"{exact['load_loop_s']:.2f} s"
    )
    result = {"cell": cell, "ranks": comm.size, "mip": main_run, "exact_tangent": exact}
    if args.study:
        levels = [0.10, 0.15, 0.20]
        study = {}
        for name, sets in {
            "max_step 0.02 (default)": {},
            "max_step 0.01": {"loading.max_step": 0.01, "loading.initial_step": 0.0025},
            "max_step 0.005": {"loading.max_step": 0.005, "loading.initial_step": 0.0025},
            "min_qp_jacobian 0.05": {"solver.min_qp_jacobian": 0.05},
        }.items():
            o = run(base | sets)
            study[name] = {
                "final_elongation": o["final_elongation"],
                "at_levels": {str(k): v for k, v in at_levels(o["history"], levels).items()},
            }
            vals = at_levels(o["history"], levels).items()
            cols = "  ".join(f"{100 * k:.0f}%: {f:.4g} lbf {a:.2f} deg" for k, (f, a) in vals)
            say(f"  {name:26s} limit {100 * o['final_elongation']:.2f} %  {cols}")
        ref = study["max_step 0.005"]["at_levels"]
        spread = {}
        for lev in map(str, levels):
            fs = [s["at_levels"][lev][0] for s in study.values() if lev in s["at_levels"]]
            angs = [s["at_levels"][lev][1] for s in study.values() if lev in s["at_levels"]]
            if lev in ref:
                spread[lev] = {
                    "force_rel": max(abs(f - ref[lev][0]) for f in fs) / abs(ref[lev][0]),
                    "angle_deg": max(abs(a - ref[lev][1]) for a in angs),
                }
        cols = ", ".join(
            f"{100 * float(k):.0f}%: force {100 * v['force_rel']:.2f} %, "
            f"angle {v['angle_deg']:.3f} deg"
            for k, v in spread.items()
        )
        say(f"largest deviation from max_step 0.005: {cols}")
        result["study"] = study
        result["study_spread"] = spread
    if comm.rank == 0:
        out = Path(__file__).parent / "results"
        out.mkdir(exist_ok=True)
        name = "bias_extension" + (f"_np{comm.size}" if comm.size > 1 else "") + ".json"
        (out / name).write_text(json.dumps(result, indent=1))
        say(f"written {out / name}")


if __name__ == "__main__":
    main()
