"""Benchmark: the thesis bias-extension case, explicit, against the implicit run.

    .venv/bin/python benchmarks/explicit_bias_extension.py [--cell 1/6] [--to 0.10]
        [--loading-time T] [--selective DT] [--lumped-time T] [--convergence]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/explicit_bias_extension.py

Runs, after a JIT warm-up:

* the implicit run to ``--to`` (its wall time is the reference);
* the explicit run with the selective tow mass (``--selective``, the target step; by
  default half the membrane's stable step) over ``--loading-time`` (by default
  1.5 s · √((2/3 in) / cell), the time that keeps K / W_int below 5 % after the first
  10 % of it: measured at cell 2/3, and the lowest in-plane frequency goes as √cell);
* the explicit run with the lumped mass only (the brief's scheme, physical mass, the tows'
  stable step ~1e-6 s) over ``--lumped-time`` (by default the time of 20 000 steps):
  a quasi-static loading time would take (loading time / dt) steps, which is printed as
  a projection from the measured cost per step.

``--convergence`` adds the force at the end against the loading time (¼, ½, 1, 2 × T)
and the target step (½ ×) with the selective mass, and against the loading time with
the lumped mass and conventional mass scaling (runs beyond ``--max-steps`` skipped).

The issue's speed benchmark is the thesis case both ways, each to its kinematic limit
(the thesis formulation stops at 19.7 % on this mesh), with the lumped mass measured over
a few thousand steps for the projection::

    .venv/bin/python benchmarks/explicit_bias_extension.py --to 0.25 --lumped-steps 2000
    .venv/bin/python benchmarks/explicit_bias_extension.py --to 0.25 --refine-implicit 0.005

(the second adds the implicit run with load steps of at most 0.5 % to the same entry:
past jamming the implicit run carries a load-step error, see ``implicit_refined``).

"Equal accuracy": the explicit run at the default settings (selective mass at half the
membrane's step, the quasi-static loading time) is converged, by the study of
``benchmarks/explicit_convergence.py``, to well below the 3 % / 0.5° by which the
implicit run is tested against it; ``implicit_vs_explicit`` gives how far the two curves
are apart over the common range (relative L2 of the force, largest angle difference).

Results are printed and written to ``benchmarks/results/explicit_bias_extension[_npN].json``
under ``runs["cell C, to E[, convergence]"]`` (other entries kept). Units: s, lbf, degrees,
lbf·in.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import time
from fractions import Fraction
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
from mpi4py import MPI

from dolfinx_preform.cases.bias_extension import BiasExtension
from dolfinx_preform.cases.bias_extension_explicit import ExplicitBiasExtension
from dolfinx_preform.config import load_case
from dolfinx_preform.references import compare

comm = MPI.COMM_WORLD
#: elongation between the explicit history rows (``--row-interval``)
ROW_INTERVAL = 0.005


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def _case(cell: float, to: float):
    return load_case(
        "bias-extension", overrides=[f"mesh.cell={cell!r}", f"loading.max_elongation={to}"]
    )


def implicit(cell: float, to: float) -> dict:
    b = BiasExtension(_case(cell, to), comm)
    cpu = time.process_time()
    out = b.run()
    cpu = time.process_time() - cpu
    end = out.history[-1]
    return {
        "cpu_s": cpu,
        "status": out.status,
        "final_elongation": out.final_elongation,
        "steps": out.steps,
        "newton_iterations": out.newton_iterations,
        "wall_s": out.wall_time,
        "force": end["force"],
        "center_half_angle": end["center_half_angle"],
        "max_sliding": end["max_sliding"],
        "history": out.history,
    }


def explicit(cell: float, to: float, **kw) -> dict:
    t = time.perf_counter()
    run = ExplicitBiasExtension(_case(cell, to), comm, row_interval=ROW_INTERVAL, **kw)
    setup = time.perf_counter() - t
    cpu = time.process_time()
    out = run.run()
    cpu = time.process_time() - cpu
    end = out.history[-1] if out.history else {}
    return {
        "cpu_s": cpu,
        "options": {k: v for k, v in kw.items()},
        "status": out.status,
        "reason": out.reason,
        "final_elongation": out.final_elongation,
        "dt_s": out.dt,
        "min_dt_s": out.min_dt,
        "stable": out.stable,
        "added_mass_ratio": out.added_mass_ratio,
        "selective_factor": out.selective_factor,
        "selective_lag": out.selective_lag,
        "steps": out.steps,
        "setup_s": setup,
        "wall_s": out.wall_time,
        "ms_per_step": 1e3 * out.wall_time / max(out.steps, 1),
        "max_kinetic_ratio_after_10pct_time": out.max_kinetic_ratio,
        "max_kinetic_ratio_after_1pct_elongation": out.max_ratio_after(elongation=0.01),
        "max_balance_error": out.max_balance_error,
        "energies_end": out.energies,
        "force": end.get("force", math.nan),
        "center_half_angle": end.get("center_half_angle", math.nan),
        "max_sliding": end.get("max_sliding", math.nan),
        "history": out.history,
    }


def show(name: str, r: dict, ref: dict):
    df = (r["force"] - ref["force"]) / ref["force"]
    say(
        f"  {name}: {r['status']} at {100 * r['final_elongation']:.2f} %, dt {r['dt_s']:.4g} s "
        f"(min {r['min_dt_s']:.4g}), {r['steps']} steps, {r['wall_s']:.1f} s "
        f"({r['ms_per_step']:.2f} ms/step); force {r['force']:.5g} lbf ({100 * df:+.3f} % vs "
        f"implicit), angle {r['center_half_angle']:.3f} deg; K/W_int max "
        f"{r['max_kinetic_ratio_after_10pct_time']:.3g} after 10 % of the time, "
        f"{r['max_kinetic_ratio_after_1pct_elongation']:.3g} after 1 % elongation; "
        f"energy balance {r['max_balance_error']:.2g}"
    )


def _results_path() -> Path:
    name = "explicit_bias_extension" + (f"_np{comm.size}" if comm.size > 1 else "") + ".json"
    return Path(__file__).parent / "results" / name


def refine_implicit(args):
    """The implicit run with smaller load steps against the stored explicit history: how
    much of the implicit-explicit gap is the implicit run's load-step error."""
    path = _results_path()
    key = f"cell {args.cell}, to {args.to:g}"
    data = json.loads(path.read_text())
    entry = data["runs"][key]
    ms = args.refine_implicit
    case = load_case(
        "bias-extension",
        overrides=[
            f"mesh.cell={float(Fraction(args.cell))!r}",
            f"loading.max_elongation={args.to}",
            f"loading.max_step={ms}",
        ],
    )
    implicit(float(Fraction(args.cell)), 0.01)  # JIT warm-up
    b = BiasExtension(case, comm)
    cpu = time.process_time()
    out = b.run()
    cpu = time.process_time() - cpu
    c = compare(out.history, entry["selective"]["history"]).as_dict()
    r = {
        "max_step": ms,
        "status": out.status,
        "final_elongation": out.final_elongation,
        "steps": out.steps,
        "newton_iterations": out.newton_iterations,
        "wall_s": out.wall_time,
        "cpu_s": cpu,
        "implicit_vs_explicit": c,
        "explicit_cpu_ratio": entry["selective"]["cpu_s"] / cpu,
        "history": out.history,
    }
    say(
        f"implicit, max_step {ms:g}: {out.status} at {100 * out.final_elongation:.2f} %, "
        f"{out.steps} steps, {out.newton_iterations} Newton iterations, {out.wall_time:.1f} s "
        f"(CPU {cpu:.1f} s); vs explicit force L2 {100 * c['force_rel_l2']:.3f} %, angle "
        f"{c['angle_max_diff_deg']:.3f} deg (to {100 * c['common_end']:.2f} %); explicit / "
        f"this CPU time {r['explicit_cpu_ratio']:.1f}"
    )
    entry.setdefault("implicit_refined", {})[f"max_step {ms:g}"] = r
    if comm.rank == 0:
        path.write_text(json.dumps(data, indent=1, default=float))
        say(f"written {path} [{key}]")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cell", default="1/6")
    ap.add_argument("--to", type=float, default=0.10)
    ap.add_argument("--loading-time", type=float, default=None)
    ap.add_argument("--selective", type=float, default=None)
    ap.add_argument("--lumped-time", type=float, default=None)
    ap.add_argument("--lumped-steps", type=int, default=20000)
    ap.add_argument("--convergence", action="store_true")
    ap.add_argument("--max-steps", type=int, default=60000)
    ap.add_argument("--no-lumped", action="store_true")
    ap.add_argument("--row-interval", type=float, default=0.005)
    ap.add_argument(
        "--refine-implicit",
        type=float,
        metavar="MAX_STEP",
        help="only run the implicit case again with loading.max_step = MAX_STEP and compare "
        "it with the explicit run stored for --cell/--to (added to that entry)",
    )
    args = ap.parse_args()
    if args.refine_implicit:
        return refine_implicit(args)
    global ROW_INTERVAL
    ROW_INTERVAL = args.row_interval
    cell = float(Fraction(args.cell))
    to = args.to
    T = args.loading_time or 1.5 * math.sqrt((2.0 / 3.0) / cell)
    say(f"bias extension 16 x 8 in, cell {args.cell} in, to {100 * to:g} %, {comm.size} rank(s)")
    # JIT warm-up (the forms are shared by both solvers)
    implicit(cell, 0.01)
    probe = ExplicitBiasExtension(_case(cell, 0.001), comm, loading_time=1e-5)
    probe.run()
    stable = probe.physical_step
    target = args.selective or 0.5 * stable.membrane
    say(
        f"stable step (physical mass): tows {stable.tow:.4g} s, membrane {stable.membrane:.4g} "
        f"s -> dt {stable.dt:.4g} s ({stable.controlling}); selective target {target:.4g} s; "
        f"loading time {T:.4g} s"
    )
    ref = implicit(cell, to)
    say(
        f"implicit: {ref['status']} at {100 * ref['final_elongation']:.2f} %, {ref['steps']} "
        f"steps, {ref['newton_iterations']} Newton iterations, {ref['wall_s']:.2f} s; force "
        f"{ref['force']:.5g} lbf, angle {ref['center_half_angle']:.3f} deg"
    )
    result = {
        "cell": cell,
        "to": to,
        "ranks": comm.size,
        "physical_stable_step": stable.as_dict(),
        "implicit": ref,
    }
    sel = explicit(cell, to, loading_time=T, selective_mass=target)
    show(f"selective mass, T = {T:.3g} s", sel, ref)
    sel["wall_ratio_to_implicit"] = sel["wall_s"] / ref["wall_s"]
    # CPU time of this process: less sensitive to other jobs on a shared machine
    sel["cpu_ratio_to_implicit"] = sel["cpu_s"] / ref["cpu_s"]
    # accuracy: the two curves over their common range (each run stops at its limit)
    sel["implicit_vs_explicit"] = compare(ref["history"], sel["history"]).as_dict()
    c = sel["implicit_vs_explicit"]
    say(
        f"  explicit / implicit wall time: {sel['wall_ratio_to_implicit']:.1f} (CPU time "
        f"{sel['cpu_ratio_to_implicit']:.1f}); over the common "
        f"range (to {100 * c['common_end']:.2f} %) force L2 {100 * c['force_rel_l2']:.3f} %, "
        f"angle {c['angle_max_diff_deg']:.3f} deg"
    )
    result["selective"] = sel
    if not args.no_lumped:
        t_l = args.lumped_time or args.lumped_steps * stable.dt
        lum = explicit(cell, to, loading_time=t_l)
        show(f"lumped mass, T = {t_l:.3g} s", lum, ref)
        steps_qs = math.ceil(T / lum["dt_s"])
        lum["quasi_static_projection"] = {
            "loading_time_s": T,
            "steps": steps_qs,
            "wall_s": steps_qs * lum["ms_per_step"] / 1e3,
        }
        lum["wall_ratio_to_implicit"] = lum["wall_s"] / ref["wall_s"]
        lum["quasi_static_projection"]["cpu_s"] = steps_qs * lum["cpu_s"] / max(lum["steps"], 1)
        lum["quasi_static_projection"]["cpu_ratio_to_implicit"] = (
            lum["quasi_static_projection"]["cpu_s"] / ref["cpu_s"]
        )
        say(
            f"  lumped mass over the quasi-static loading time {T:.3g} s: {steps_qs} steps, "
            f"~{steps_qs * lum['ms_per_step'] / 3.6e6:.2f} h projected "
            f"({steps_qs * lum['ms_per_step'] / 1e3 / ref['wall_s']:.0f} x the implicit run)"
        )
        result["lumped"] = lum
    if args.convergence:
        study = {}
        runs = [
            (f"selective {target:.3g} s, T x {f:g}", {"loading_time": f * T,
                                                       "selective_mass": target})
            for f in (0.25, 0.5, 1.0, 2.0)
        ]  # fmt: skip
        half = {"loading_time": T, "selective_mass": target / 2}
        runs.append((f"selective {target / 2:.3g} s, T x 1", half))
        dt0 = stable.dt
        for f in (0.05, 0.1, 0.2):
            runs.append((f"lumped, T x {f:g}", {"loading_time": f * T}))
        for s in (10.0, 30.0):
            runs.append(
                (f"lumped, mass scaled to {s:g} x dt, T x {0.1 * s:g}",
                 {"loading_time": 0.1 * s * T, "mass_scaling": s * dt0})
            )  # fmt: skip
        for name, kw in runs:
            dt_est = kw.get("selective_mass") or kw.get("mass_scaling") or dt0
            if kw["loading_time"] / dt_est > args.max_steps:
                say(f"  {name}: skipped (~{kw['loading_time'] / dt_est:.0f} steps)")
                continue
            r = explicit(cell, to, **kw)
            r.pop("history")
            r["force_rel_to_implicit"] = (r["force"] - ref["force"]) / ref["force"]
            study[name] = r
            show(name, r, ref)
        result["convergence"] = study
    if comm.rank == 0:
        out = Path(__file__).parent / "results"
        out.mkdir(exist_ok=True)
        name = "explicit_bias_extension" + (f"_np{comm.size}" if comm.size > 1 else "") + ".json"
        # one entry per (cell, elongation, study) so that runs at several sizes accumulate
        runs = {}
        if (out / name).exists():
            try:
                runs = json.loads((out / name).read_text()).get("runs", {})
            except (ValueError, AttributeError):
                runs = {}
        key = f"cell {args.cell}, to {to:g}" + (", convergence" if args.convergence else "")
        runs[key] = result
        (out / name).write_text(json.dumps({"runs": runs}, indent=1, default=float))
        say(f"written {out / name} [{key}]")


if __name__ == "__main__":
    main()
