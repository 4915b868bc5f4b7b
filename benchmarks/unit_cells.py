"""Benchmark: the thesis' unit-cell comparison (§2.4, §3.4.1–3.4.3), implicitly.

    .venv/bin/python benchmarks/unit_cells.py [--reduced] [--scan]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/unit_cells.py

Runs :func:`dolfinx_preform.cases.unit_cell_study.run_study`: the rack-edge pinned ±50°
8 × 4 in preform with the Mooney–Rivlin shells to 40 % elongation (where does it jam?),
the tongue-and-groove and the checkerboard 16 × 8 in ±45° specimens with the transition
medium to 10 % (the ε_xx profile along y). ``--scan`` first reruns the pinned model for
several Mooney–Rivlin stiffening constants C30 (the thesis tuned its constants until the
centre jammed at 18°; this is how :data:`~dolfinx_preform.materials.mooney_rivlin.
THESIS_TUNED` was picked) and records the knee angle of each.

Writes ``benchmarks/results/unit_cells.json`` (``unit_cells_reduced.json`` with
``--reduced``) and ``unit_cells.png`` next to it. Units: inch, lbf, s, psi; degrees.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
from mpi4py import MPI

from dolfinx_preform.api import build_case
from dolfinx_preform.cases.unit_cell_study import (
    UnitCellBiasExtension,
    jamming,
    plot_study,
    run_study,
    study_sizes,
)
from dolfinx_preform.materials.mooney_rivlin import THESIS_TUNED, MooneyRivlinParameters

comm = MPI.COMM_WORLD
RESULTS = Path(__file__).resolve().parent / "results"


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def scan(reduced: bool, values) -> list[dict]:
    sizes = study_sizes(reduced)
    case = build_case("bias-extension", {"loading.max_elongation": sizes.pinned_elongation})
    rows = []
    for c30 in values:
        mr = MooneyRivlinParameters(C30=c30)
        t = time.perf_counter()
        run = UnitCellBiasExtension(case, sizes.pinned, "mooney-rivlin", comm, mr)
        res = run.run()
        e = [0.0] + [r["elongation"] for r in res.history]
        f = [0.0] + [r["force"] for r in res.history]
        a = [sizes.pinned.fiber_angle] + [r["center_half_angle"] for r in res.history]
        jam = jamming(e, f, a) if len(e) >= 6 else None
        rows.append({"C30": c30, "status": res.status, "jamming": jam,
                     "wall_time": time.perf_counter() - t})  # fmt: skip
        if jam:
            say(
                f"  C30 = {c30:7.3g} psi: {res.status}, knee at "
                f"{100 * jam['knee_elongation']:.1f} % elongation, {jam['knee_half_angle']:.2f} deg"
            )
        else:
            say(f"  C30 = {c30:7.3g} psi: {res.status} ({res.reason})")
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reduced", action="store_true", help="the CI sizes")
    ap.add_argument("--scan", action="store_true", help="scan the Mooney–Rivlin C30 first")
    args = ap.parse_args()
    command = "benchmarks/unit_cells.py" + (" --reduced" if args.reduced else "")
    result = {"ranks": comm.size, "command": command + (" --scan" if args.scan else "")}
    if args.scan:
        say("Mooney–Rivlin C30 scan (pinned ±50°):")
        result["c30_scan"] = scan(args.reduced, [2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0])
    t = time.perf_counter()
    out = run_study(args.reduced, comm, THESIS_TUNED, progress=lambda m: say(f"running {m}"))
    result["study_wall_time"] = time.perf_counter() - t
    result |= out
    pin = out["rack_edge_pinned"]
    jam = pin["jamming"]
    say(f"rack-edge pinned: {pin['status']} ({pin['reason']}); {pin['counts']}")
    if jam:
        say(
            f"  knee at {100 * jam['knee_elongation']:.1f} % elongation, centre half angle "
            f"{jam['knee_half_angle']:.2f} deg; stiffness x{jam['stiffness_ratio']:.3g}; "
            f"final {jam['final_half_angle']:.2f} deg at {100 * jam['final_elongation']:.0f} %"
        )
    for key in ("tongue_groove", "checkerboard"):
        r = out[key]
        m = r["eps_xx"]
        say(f"{key}: {r['status']}; {r['counts']}")
        if m:
            say(
                f"  eps_xx at {100 * r['compare_elongation']:.0f} %: mean {m['mean_eps_xx']:.4f}, "
                f"column spread {100 * m['column_spread']:.2f} %, oscillation "
                f"{m['oscillation']:.3f}, column alternation {m['column_alternation']:.3f}"
            )
    if comm.rank == 0:
        RESULTS.mkdir(exist_ok=True)
        stem = (
            "unit_cells"
            + ("_reduced" if args.reduced else "")
            + (f"_np{comm.size}" if comm.size > 1 else "")
        )
        (RESULTS / f"{stem}.json").write_text(json.dumps(result, indent=1) + "\n")
        plot_study(out, RESULTS / f"{stem}.png")
        say(f"wrote {RESULTS / stem}.json and .png")


if __name__ == "__main__":
    main()
