"""Benchmark: how far the sliding-tow variant gets, and how its answer depends on the
penalty k_normal and the sliding stiffness k_slide.

    .venv/bin/python benchmarks/bias_extension_sliding.py [--cell 1/6] [--to 0.3]

For each (k_slide, k_normal) it runs the bias-extension case with
``model.formulation = "sliding"`` and reports status, the elongation reached, force and
centre half angle at 20 / 25 / 30 %, Newton iterations and wall time; the thesis model
on the same mesh is the first row. Written to benchmarks/results/bias_extension_sliding.json.
Units: lbf, degrees, s; stiffnesses in lbf/in².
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
from dolfinx_preform.solver.sliding import DEFAULT_K_SLIDE

comm = MPI.COMM_WORLD


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cell", default="1/6")
    ap.add_argument("--to", type=float, default=0.3)
    args = ap.parse_args()
    h = float(Fraction(args.cell))
    ks0 = DEFAULT_K_SLIDE
    variants = [("thesis model", {"model.formulation": "thesis"})]
    for ks, kn in ((ks0, 1000 * ks0), (ks0, 500 * ks0), (ks0, 2000 * ks0), (ks0 / 2, 500 * ks0)):
        variants.append(
            (
                f"sliding k_s={ks:.3g} k_n={kn:.4g}",
                {"model.formulation": "sliding", "model.k_slide": ks, "model.k_normal": kn},
            )
        )
    # numerical parameters of the sliding default (the penalty halved above; these two)
    slide = {"model.formulation": "sliding"}
    variants.append(("sliding, max_step 0.01", {**slide, "loading.max_step": 0.01}))
    variants.append(("sliding, min_qp_jacobian 0.05", {**slide, "solver.min_qp_jacobian": 0.05}))
    rows = []
    for name, sets in variants:
        overrides = [f"mesh.cell={h!r}", f"loading.max_elongation={args.to}"]
        overrides += [f"{k}={v}" for k, v in sets.items()]
        run = BiasExtension(load_case("bias-extension", overrides=overrides), comm)
        t = time.perf_counter()
        out = run.run()
        wall = time.perf_counter() - t
        e = np.array([r["elongation"] for r in out.history])
        at = {}
        for lev in (0.20, 0.25, 0.30):
            k = np.flatnonzero(np.isclose(e, lev, atol=1e-12))
            if k.size:
                r = out.history[k[0]]
                at[f"{lev:.2f}"] = {"force": r["force"], "angle": r["center_half_angle"]}
        row = {
            "variant": name,
            "status": out.status,
            "reason": out.reason,
            "final_elongation": out.final_elongation,
            "newton_iterations": out.newton_iterations,
            "wall_s": wall,
            "min_corner_jacobian": min(r["min_jacobian"] for r in out.history),
            "at": at,
        }
        rows.append(row)
        if comm.rank == 0:
            vals = "  ".join(
                f"{k}: {v['force']:.4g} lbf {v['angle']:.2f} deg" for k, v in at.items()
            )
            print(
                f"{name:34s} {out.status:9s} {100 * out.final_elongation:6.2f} %  "
                f"{out.newton_iterations:4d} its {wall:6.1f} s  {vals}",
                flush=True,
            )
    spread = numerical_spread(rows, f"sliding k_s={ks0:.3g} k_n={1000 * ks0:.4g}")
    if comm.rank == 0:
        for lev, d in spread.items():
            print(
                f"numerical parameters at {lev}: force within {100 * d['force_rel']:.2f} %, "
                f"angle within {d['angle_deg']:.3f} deg (of {d['variants']})",
                flush=True,
            )
        out_dir = Path(__file__).parent / "results"
        out_dir.mkdir(exist_ok=True)
        (out_dir / "bias_extension_sliding.json").write_text(
            json.dumps(
                {"cell": h, "to": args.to, "rows": rows, "numerical_spread": spread}, indent=1
            )
        )


def numerical_spread(rows, default: str) -> dict:
    """Largest change of force (relative) and centre angle (deg) at each level against the
    default sliding run, over the runs that differ from it only in a numerical parameter
    (k_normal halved, max_step, min_qp_jacobian) and got that far."""
    by = {r["variant"]: r for r in rows}
    base = by[default]["at"]
    ks0 = DEFAULT_K_SLIDE
    numerical = [
        f"sliding k_s={ks0:.3g} k_n={500 * ks0:.4g}",
        "sliding, max_step 0.01",
        "sliding, min_qp_jacobian 0.05",
    ]
    spread = {}
    for lev, b in base.items():
        got = [(n, by[n]["at"][lev]) for n in numerical if n in by and lev in by[n]["at"]]
        if got:
            spread[lev] = {
                "force_rel": max(abs(v["force"] / b["force"] - 1.0) for _, v in got),
                "angle_deg": max(abs(v["angle"] - b["angle"]) for _, v in got),
                "variants": [n for n, _ in got],
            }
    return spread


if __name__ == "__main__":
    main()
