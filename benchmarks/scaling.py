"""Benchmark: the bias-extension case at cell sizes h, h/2, h/4 (h = 1/6 in, the thesis').

One configuration per invocation, run under the MPI launcher you want::

    .venv/bin/python benchmarks/scaling.py --refine 1 --formulation sliding --linear-solver mumps
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/scaling.py --refine 4 --to 0.25

``--refine r`` gives the cell h/r (r = 1, 2, 4: 4608, 18432, 73728 shells and as many
trusses) and tows 0.21/r in wide (narrower than their spacing h√2/r; the records before
session 21 kept 0.21 in, which overlap from h/2 on and which a case now rejects). The run
goes to ``--to`` (default 25 %) with ``model.formulation`` given by ``--formulation``
(the thesis model stops at its convexity limit near 20 %; ``sliding`` passes 25 %) and
the linear solver ``--linear-solver`` (``mumps`` LU or ``iterative``: CG + block-Jacobi
ICC(1), :data:`dolfinx_preform.solver.newton.LINEAR_SOLVERS`). A short JIT warm-up run on
the same mesh size precedes the timed one (form compilation is cached on disk and is
left out of the timings).

Measured per configuration: wall time (set-up and load loop), steps, Newton
iterations, time per iteration (split into residual assembly, Jacobian assembly and the
rest of SNES: the linear solve), peak resident memory per rank (``getrusage``
``ru_maxrss``, the whole process: Python, PETSc, MUMPS) and the elongation reached. The
record is merged into ``benchmarks/results/scaling.json`` under the key
``"<formulation>/<linear solver>/h<r>/np<ranks>/to<to>"``.

``--driver`` runs a list of configurations, each as its own process (serially and under
``mpiexec -n N``, ``--ranks 1,2``), then ``--fit`` fits the growth exponent α of the cost
per Newton iteration with the number of shells n (t_it ∝ n^α, least squares in log-log)
for every (formulation, solver, ranks) series with two or more sizes, and stores it under
``"fits"``. Units: s, MiB, lbf, degrees.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "scaling.json"
THESIS_CELL = 1 / 6  # in


def key_of(formulation: str, solver: str, refine: int, ranks: int, to: float) -> str:
    return f"{formulation}/{solver}/h{refine}/np{ranks}/to{to:g}"


def _merge_json(path: Path, update) -> dict:
    """Read ``path`` (or {}), apply ``update(data)``, write it atomically; return the data."""
    data = json.loads(path.read_text()) if path.exists() else {}
    update(data)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return data


def _peak_rss_mib() -> float:
    # Linux: ru_maxrss is in KiB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_one(args) -> dict:
    with contextlib.suppress(ImportError):  # the PyPI wheel's MPI preload; not on Debian
        import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
    from mpi4py import MPI

    from dolfinx_preform.cases.bias_extension import BiasExtension
    from dolfinx_preform.config import TowConfig, load_case

    comm = MPI.COMM_WORLD
    cell = THESIS_CELL / args.refine
    base = [
        f"mesh.cell={cell!r}",
        # the tows narrowed with the cell: 0.21 in ones overlap at h/2 (spacing 0.118 in),
        # which the case rejects since session 21 (the records before it kept 0.21 in)
        f"tows.width={TowConfig().width / args.refine!r}",
        f"model.formulation={args.formulation}",
        f"solver.linear_solver={args.linear_solver}",
        f"solver.stage_passes={args.stage_passes}",
        "output.fields=false",
        "output.plots=false",
    ]

    def build(extra):
        case = load_case("bias-extension", overrides=base + extra)
        t = time.perf_counter()
        b = BiasExtension(case, comm)
        return b, time.perf_counter() - t

    if not args.no_warmup:  # compile the forms of this configuration (cached on disk)
        w, _ = build(["loading.max_elongation=0.005", "loading.output_levels=[]"])
        w.run()
        del w
    b, setup = build([f"loading.max_elongation={args.to!r}"])
    t0 = time.perf_counter()
    out = b.run()
    wall = time.perf_counter() - t0
    s = b.system
    its = max(out.newton_iterations, 1)
    newton = comm.allreduce(b.newton.solve_time, op=MPI.MAX)
    res = comm.allreduce(s.timers["residual"], op=MPI.MAX)
    jac = comm.allreduce(s.timers["jacobian"], op=MPI.MAX)
    rss = comm.gather(_peak_rss_mib(), root=0)
    counts = b.preform.counts()
    ndofs = b.system.F.getSize()
    rec = {
        "formulation": args.formulation,
        "linear_solver": args.linear_solver,
        "refine": args.refine,
        "cell_in": cell,
        "ranks": comm.size,
        "to": args.to,
        "stage_passes": args.stage_passes,
        "shells": counts["shells"],
        "trusses": counts["trusses"],
        "unknowns": ndofs,
        "status": out.status,
        "reason": out.reason,
        "final_elongation": out.final_elongation,
        "steps": out.steps,
        "attempts": out.attempts,
        "newton_iterations": out.newton_iterations,
        "setup_s": setup,
        "load_loop_s": wall,
        "total_s": setup + wall,
        "per_iteration_s": newton / its,
        "per_iteration_split_s": {
            "residual_assembly": res / its,
            "jacobian_assembly": jac / its,
            "linear_solve_and_rest": (newton - res - jac) / its,
        },
        "peak_rss_mib_per_rank": rss,
        "final_force_lbf": out.history[-1]["force"] if out.history else None,
        "final_center_half_angle_deg": (
            out.history[-1]["center_half_angle"] if out.history else None
        ),
        "host": platform.node(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "note": args.note,
    }
    if comm.rank == 0:
        k = key_of(args.formulation, args.linear_solver, args.refine, comm.size, args.to)
        if not args.no_save:
            _merge_json(Path(args.results), lambda d: d.setdefault("runs", {}).__setitem__(k, rec))
        print(
            f"{k}: {out.status} at {100 * out.final_elongation:.2f} %, {counts['shells']} shells, "
            f"{ndofs} unknowns, {out.steps} steps, {out.newton_iterations} Newton its, "
            f"load loop {wall:.1f} s (setup {setup:.1f} s), {1e3 * newton / its:.0f} ms/it, "
            f"peak RSS per rank {', '.join(f'{m:.0f}' for m in rss)} MiB",
            flush=True,
        )
    return rec


def fit(results: Path) -> dict:
    """Growth exponents α of the time per Newton iteration, t_it ∝ shells^α."""
    import numpy as np

    def update(data):
        series: dict[str, list[tuple[int, float]]] = {}
        for rec in data.get("runs", {}).values():
            if rec.get("newton_iterations", 0) <= 0:
                continue
            s = f"{rec['formulation']}/{rec['linear_solver']}/np{rec['ranks']}"
            series.setdefault(s, []).append((rec["shells"], rec["per_iteration_s"]))
        fits = {}
        for s, pts in sorted(series.items()):
            pts = sorted(set(pts))
            n = np.array([p[0] for p in pts], float)
            if len(np.unique(n)) < 2:
                continue
            t = np.array([p[1] for p in pts], float)
            alpha, _ = np.polyfit(np.log(n), np.log(t), 1)
            fits[s] = {"shells": n.tolist(), "per_iteration_s": t.tolist(), "alpha": float(alpha)}
            print(f"{s}: t_it ∝ n^{alpha:.2f} over n = {n.astype(int).tolist()}")
        data["fits"] = fits

    return _merge_json(results, update)


def driver(args) -> int:
    """Each configuration in its own process: ranks × refine × solvers."""
    here = Path(__file__).resolve()
    mpiexec = Path(sys.executable).with_name("mpiexec")
    worst = 0
    for ranks in [int(r) for r in args.ranks.split(",")]:
        for refine in [int(r) for r in args.refines.split(",")]:
            for solver in args.linear_solvers.split(","):
                cmd = [
                    sys.executable,
                    str(here),
                    "--refine",
                    str(refine),
                    "--formulation",
                    args.formulation,
                    "--linear-solver",
                    solver,
                    "--to",
                    repr(args.to),
                    "--stage-passes",
                    str(args.stage_passes),
                    "--results",
                    str(args.results),
                    "--note",
                    args.note,
                ]
                if ranks > 1:
                    cmd = [str(mpiexec), "-n", str(ranks), *cmd]
                print("$", " ".join(cmd), flush=True)
                t = time.perf_counter()
                rc = subprocess.call(cmd)
                print(f"  exit {rc} after {time.perf_counter() - t:.0f} s", flush=True)
                worst = max(worst, rc)
    fit(Path(args.results))
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--refine", type=int, default=1, choices=[1, 2, 4, 8], help="cell = h/r")
    ap.add_argument("--formulation", default="sliding", choices=["thesis", "sliding"])
    ap.add_argument("--linear-solver", default="mumps", choices=["mumps", "iterative"])
    ap.add_argument("--to", type=float, default=0.25, help="elongation to reach (fraction)")
    ap.add_argument(
        "--stage-passes", type=int, default=4, help="solver.stage_passes (0: stage lags a step)"
    )
    ap.add_argument("--results", default=str(RESULTS), help="JSON file to merge into")
    ap.add_argument("--note", default="", help="free text stored with the record")
    ap.add_argument("--no-warmup", action="store_true", help="skip the JIT warm-up run")
    ap.add_argument("--no-save", action="store_true", help="print only")
    ap.add_argument("--driver", action="store_true", help="run a list of configurations")
    ap.add_argument("--ranks", default="1,2", help="driver: MPI ranks, comma-separated")
    ap.add_argument("--refines", default="1,2,4", help="driver: refinements, comma-separated")
    ap.add_argument("--linear-solvers", default="mumps,iterative", help="driver: solvers")
    ap.add_argument("--fit", action="store_true", help="only fit the exponents of the JSON")
    args = ap.parse_args(argv)
    if args.fit:
        fit(Path(args.results))
        return 0
    if args.driver:
        return driver(args)
    rec = run_one(args)
    return 0 if math.isclose(rec["final_elongation"], args.to, rel_tol=1e-9) else 1


if __name__ == "__main__":
    sys.exit(main())
