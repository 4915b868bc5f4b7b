"""Benchmark: how the explicit bias-extension result converges with its own time step,
loading time and mass model; the basis of the reference tolerances (issue 5).

    .venv/bin/python benchmarks/explicit_convergence.py [--cell 2/3] [--to 0.30] [--lumped]

On the reduced specimen (16 × 8 in, default cell 2/3 in, thesis formulation, requested to
``--to``: the run stops at the kinematic limit), runs the explicit solver with

* the selective tow mass at the default target step (half the membrane's stable step,
  ``AUTO_TARGET``) over the loading time T0 (the quasi-static estimate) × ½, 1, 2, 4;
* the target step halved and quartered at T0 × 2 (the references' settings are
  T0 × 2 with the target halved);
* conventional mass scaling to the default target at T0 (every element's density raised:
  on this uniform mesh a change of time scale, so far from quasi-static);
* with ``--lumped``, the physical lumped mass (tows' step ~4e-6 s) over T0 × 1
  (~3.7e5 steps: minutes).

Each run's force curve (relative L2 over the common range) and centre angle (largest
difference) are compared with the finest run (T0 × 4 at the default target, and the
halved target at T0 × 2; the study's "converged" answer is the latter) and with the
implicit run; also reported: steps, wall time, the largest K / W_int after 10 % of the
loading time, the final (limit) elongation. Written to
``benchmarks/results/explicit_convergence.json`` under ``"cell C, to E"``; timings on a
contended 2-core machine. Units: s, lbf, deg.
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
from mpi4py import MPI

from dolfinx_preform.cases.bias_extension import BiasExtension
from dolfinx_preform.cases.bias_extension_explicit import (
    AUTO_TARGET,
    ExplicitBiasExtension,
    quasi_static_loading_time,
)
from dolfinx_preform.config import load_case
from dolfinx_preform.references import compare

comm = MPI.COMM_WORLD


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def _case(cell: str, to: float):
    return load_case(
        "bias-extension", overrides=[f"mesh.cell={cell}", f"loading.max_elongation={to}"]
    )


def _hist(history):
    return {k: [r[k] for r in history] for k in ("elongation", "force", "center_half_angle")}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cell", default="2/3")
    ap.add_argument("--to", type=float, default=0.30)
    ap.add_argument("--lumped", action="store_true", help="add the physical lumped mass run")
    ap.add_argument("--row-interval", type=float, default=0.0025)
    args = ap.parse_args()
    case = _case(args.cell, args.to)
    spec = case.mesh.spec()
    T0 = quasi_static_loading_time(spec)
    t = time.perf_counter()
    imp = BiasExtension(case, comm).run()
    imp_wall = time.perf_counter() - t
    say(
        f"implicit: {imp.status} at {100 * imp.final_elongation:.2f} %, {imp.steps} steps, "
        f"{imp_wall:.1f} s"
    )
    probe = ExplicitBiasExtension(_case(args.cell, 0.001), comm, loading_time=1e-4)
    target = AUTO_TARGET * probe.physical_step.membrane
    tow = probe.physical_step.tow
    say(f"T0 = {T0:.4g} s, default target step {target:.4g} s (tows' physical {tow:.4g} s)")
    runs = [
        ("selective, T0 x 0.5", {"loading_time": 0.5 * T0, "selective_mass": target}),
        ("selective, T0 x 1", {"loading_time": T0, "selective_mass": target}),
        ("selective, T0 x 2", {"loading_time": 2 * T0, "selective_mass": target}),
        ("selective, T0 x 4", {"loading_time": 4 * T0, "selective_mass": target}),
        ("selective target/2, T0 x 2", {"loading_time": 2 * T0, "selective_mass": target / 2}),
        ("selective target/4, T0 x 2", {"loading_time": 2 * T0, "selective_mass": target / 4}),
        ("mass scaled to target, T0 x 1", {"loading_time": T0, "mass_scaling": target}),
    ]
    if args.lumped:
        runs.append(("lumped (physical), T0 x 1", {"loading_time": T0}))
    results = {}
    for name, kw in runs:
        x = ExplicitBiasExtension(case, comm, row_interval=args.row_interval, **kw)
        out = x.run()
        results[name] = {
            "options": kw,
            "status": out.status,
            "final_elongation": out.final_elongation,
            "dt_s": out.dt,
            "min_dt_s": out.min_dt,
            "steps": out.steps,
            "wall_s": out.wall_time,
            "max_kinetic_ratio": out.max_kinetic_ratio,
            "max_balance_error": out.max_balance_error,
            "history": _hist(out.history),
        }
        say(
            f"  {name}: {out.status} at {100 * out.final_elongation:.2f} %, {out.steps} steps, "
            f"{out.wall_time:.1f} s, K/W_int max {out.max_kinetic_ratio:.3g}"
        )
    finest = results["selective target/2, T0 x 2"]["history"]
    finest_T = results["selective, T0 x 4"]["history"]
    for name, r in results.items():
        r["vs_converged"] = compare(r["history"], finest).as_dict()
        r["vs_T0x4"] = compare(r["history"], finest_T).as_dict()
        r["implicit_vs_this"] = compare(_hist(imp.history), r["history"]).as_dict()
        c, i = r["vs_converged"], r["implicit_vs_this"]
        say(
            f"  {name}: vs converged force L2 {100 * c['force_rel_l2']:.3f} %, angle "
            f"{c['angle_max_diff_deg']:.3f} deg (to {100 * c['common_end']:.2f} %); implicit vs "
            f"it: {100 * i['force_rel_l2']:.3f} %, {i['angle_max_diff_deg']:.3f} deg"
        )
    result = {
        "cell": float(Fraction(args.cell)),
        "requested_elongation": args.to,
        "ranks": comm.size,
        "T0_s": T0,
        "default_target_step_s": target,
        "implicit": {
            "status": imp.status,
            "final_elongation": imp.final_elongation,
            "steps": imp.steps,
            "wall_s": imp_wall,
            "history": _hist(imp.history),
        },
        "explicit": results,
        "note": "wall times on a 2-core machine shared with other jobs",
    }
    if comm.rank == 0:
        out = Path(__file__).parent / "results"
        out.mkdir(exist_ok=True)
        name = "explicit_convergence" + (f"_np{comm.size}" if comm.size > 1 else "") + ".json"
        runs_all = {}
        if (out / name).exists():
            runs_all = json.loads((out / name).read_text()).get("runs", {})
        key = f"cell {args.cell}, to {args.to:g}"
        runs_all[key] = result
        (out / name).write_text(json.dumps({"runs": runs_all}, indent=1, default=float))
        say(f"written {out / name} [{key}]")


if __name__ == "__main__":
    main()
