"""Benchmark: how the explicit result of the sliding-tow bias extension converges with its
own loading time, time step / membrane mass scaling and mass model; the basis of the
sliding reference's tolerances (issue 5).

    .venv/bin/python benchmarks/explicit_sliding_convergence.py [--cell 2/3] [--to 0.26]
        [--only NAME ...] [--lumped]

On the reduced specimen (16 × 8 in, cell 2/3 in, ``model.formulation = "sliding"``, to
26 %), the explicit solver (:mod:`dolfinx_preform.solver.explicit_sliding`) runs with

* ``T 1.5``, ``T 3``, ``T 6``: the selective tow mass and the default target step (0.7 of
  the tie's limit times the safety factor: 2.59e-5 s; the membrane nodes raised to about
  the tows' mass) over loading times of 1.5, 3 and 6 s; ``T 3`` is the reference's setting
  (``tests/reference/bias_extension_sliding_cell_2_3.csv``);
* ``target/2, T 3``: half that target step, which also changes the membrane's mass scaling
  (the membrane nodes get m_s = 0.14 m_t instead of 0.96 m_t) and quadruples the
  selective factor;
* with ``--lumped``: ``lumped, T 1.5``, the physical lumped mass (no selective mass, no
  scaling: the membrane at 1 % of the fibre's density, step 4.1e-6 s, ~3.7e5 steps).

Each run is compared with the ``T 3`` run (force: relative L2 over the common range; centre
half angle: largest difference) and the implicit run with each. Reported: steps, step,
wall time, added-mass ratio, the largest K / W_int after 10 % of the loading time, the
energy balance. Written to ``benchmarks/results/explicit_sliding_convergence.json`` (runs
merged by name, so ``--only`` / ``--lumped`` add to an earlier file; ``--out STEM`` another
file, compared with the reference file, which holds the ``T 3`` history); timings on a
2-core machine shared with other jobs. Units: s, lbf, deg.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel's MPI preload; absent on Debian
    import dolfinx_solver  # noqa: F401
from mpi4py import MPI

from dolfinx_preform.cases.bias_extension import BiasExtension
from dolfinx_preform.cases.bias_extension_explicit import ExplicitBiasExtension
from dolfinx_preform.config import load_case
from dolfinx_preform.references import compare, read_reference, reference_path

comm = MPI.COMM_WORLD
BASE = "T 3"


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def _case(cell: str, to: float):
    sets = [
        f"mesh.cell={cell}",
        f"loading.max_elongation={to}",
        "model.formulation=sliding",
        "solver.stage_rule=path",
    ]
    return load_case("bias-extension", overrides=sets)


def _hist(history):
    return {k: [r[k] for r in history] for k in ("elongation", "force", "center_half_angle")}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cell", default="2/3")
    ap.add_argument("--to", type=float, default=0.26)
    ap.add_argument("--only", action="append", help="run only these (names as below)")
    ap.add_argument("--lumped", action="store_true", help="the physical lumped mass run")
    ap.add_argument("--row-interval", type=float, default=0.0025)
    ap.add_argument("--out", default="explicit_sliding_convergence", help="results file stem")
    args = ap.parse_args()
    case = _case(args.cell, args.to)
    t = time.perf_counter()
    imp = BiasExtension(case, comm).run()
    imp_wall = time.perf_counter() - t
    say(f"implicit: {imp.status} at {100 * imp.final_elongation:.2f} %, {imp.steps} steps, "
        f"{imp_wall:.1f} s")  # fmt: skip
    probe = ExplicitBiasExtension(case, comm, loading_time=1.0, selective_mass="auto")
    target = probe.dt
    say(f"default target step {target:.4g} s; physical {probe.physical_step.as_dict()}")
    runs = {
        "T 1.5": {"loading_time": 1.5, "selective_mass": target},
        "T 3": {"loading_time": 3.0, "selective_mass": target},
        "T 6": {"loading_time": 6.0, "selective_mass": target},
        "target/2, T 3": {"loading_time": 3.0, "selective_mass": target / 2},
    }
    if args.lumped:
        runs["lumped, T 1.5"] = {"loading_time": 1.5}
    chosen = args.only or [n for n in runs if n != "lumped, T 1.5" or args.lumped]
    out_dir = Path(__file__).parent / "results"
    name = args.out + (f"_np{comm.size}" if comm.size > 1 else "") + ".json"
    path = out_dir / name
    results = {}
    if path.exists():
        results = json.loads(path.read_text()).get("explicit", {})
    for key in chosen:
        kw = runs[key]
        x = ExplicitBiasExtension(case, comm, row_interval=args.row_interval, **kw)
        out = x.run()
        results[key] = {
            "options": kw,
            "status": out.status,
            "final_elongation": out.final_elongation,
            "dt_s": out.dt,
            "min_dt_s": out.min_dt,
            "stable": out.stable,
            "added_mass_ratio": out.added_mass_ratio,
            "selective_factor": out.selective_factor,
            "steps": out.steps,
            "wall_s": out.wall_time,
            "max_kinetic_ratio": out.max_kinetic_ratio,
            "max_balance_error": out.max_balance_error,
            "history": _hist(out.history),
        }
        say(f"  {key}: {out.status} at {100 * out.final_elongation:.2f} %, {out.steps} steps "
            f"of {out.dt:.4g} s, {out.wall_time:.1f} s, added mass {out.added_mass_ratio:.3g}, "
            f"K/W_int max {out.max_kinetic_ratio:.3g}")  # fmt: skip
    base = results.get(BASE, {}).get("history")
    if base is None:  # the reference file: the same settings, the same history
        base = read_reference(reference_path("bias_extension_sliding_cell_2_3"))[0]
    for key, r in results.items():
        r["vs_base"] = compare(r["history"], base).as_dict()
        r["implicit_vs_this"] = compare(_hist(imp.history), r["history"]).as_dict()
        c, i = r["vs_base"], r["implicit_vs_this"]
        say(f"  {key}: vs {BASE} force L2 {100 * c['force_rel_l2']:.3f} %, "
            f"angle {c['angle_max_diff_deg']:.3f} deg; implicit vs it: "
            f"{100 * i['force_rel_l2']:.3f} %, {i['angle_max_diff_deg']:.3f} deg "
            f"(to {100 * i['common_end']:.2f} %)")  # fmt: skip
    result = {
        "cell": args.cell,
        "requested_elongation": args.to,
        "ranks": comm.size,
        "default_target_step_s": target,
        "physical_stable_step": probe.physical_step.as_dict(),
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
        out_dir.mkdir(exist_ok=True)
        path.write_text(json.dumps(result, indent=1, default=float))
        say(f"written {path}")


if __name__ == "__main__":
    main()
