"""Benchmark: how the explicit shallow drape converges with its own time step, mass model
and mass scale, and how far the implicit drape is from it; the basis of the drape
reference (issue 5, ``dolfinx_preform/references_drape.py``).

    .venv/bin/python benchmarks/explicit_drape_convergence.py [--only NAME ...] [--bending D]

The reduced drape of CI (cell 1/2 in, 256 + 256 elements, punch radius 2 in at 1 in/s to
0.2 in, bending stiffness D: by default the reference's, 3.4e-6 lbf·in) is run explicitly
by each member below and compared with the reference in tests/reference/
(``drape_cell_1_2``: mass scale 0.0001, selective tow mass, safety 0.9; read from its
files, made by ``python -m dolfinx_preform.references``): mean punch force
over each 0.005 in of travel (relative L2 over the common rows), pole half angle (largest
difference), shape (largest nodal distance over the penetration at 0.1 and 0.2 in). The
time-step and mass-model variants are also compared with the member they vary, and each
implicit member (default steps; ``-fine``: steps of at most 0.0025 in) with the explicit
run at its mass scale (:func:`~dolfinx_preform.references_drape.compare_drape`, as the
test does). Reported per member: time steps and step, or steps and Newton iterations;
wall time; kinetic energy over the punch work and over the internal energy at the end;
the explicit energy-balance error; backward Euler's dissipation over the punch work.

Members (names):

* ``ms0.01-selective`` mass scale 0.01, selective tow mass, safety 0.9;
* ``ms0.01-selective-dt/2`` the same with the step halved (safety 0.45): time step;
* ``ms0.01-lumped`` the implicit run's lumped mass at mass scale 0.01, to 0.1 in only
  (3.3e5 steps of 3.05e-7 s): mass model;
* ``ms0.0003-selective``, ``ms0.001-selective``, ``ms0.003-selective``,
  ``ms0.1-selective``, ``ms1-lumped``: mass scale (``ms1-lumped`` is the case's own mass
  and speed, the dynamic problem the implicit default solves);
* ``implicit-msX``, ``implicit-msX-fine`` the implicit run at mass scale X.

Each member's raw result is kept in ``--cache`` (members found there are not re-run);
the results are merged into ``benchmarks/results/explicit_drape_convergence.json``, one
section per bending stiffness (the section without bending was measured against the
previous reference, made without it at mass scale 0.0003).
Timings on a contended 2-core machine. Units: in, lbf, s, deg, lbf·in.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pickle
import time
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel's MPI preload; absent on Debian
    import dolfinx_solver  # noqa: F401
import numpy as np
from mpi4py import MPI

from dolfinx_preform.cases.drape import Drape
from dolfinx_preform.cases.drape_explicit import ExplicitDrape
from dolfinx_preform.config import load_case
from dolfinx_preform.references import REFERENCE_DIR
from dolfinx_preform.references_drape import (
    DRAPE_REFERENCES,
    compare_drape,
    node_table,
    read_drape_reference,
    read_shape,
    shape_path,
)

comm = MPI.COMM_WORLD
RESULTS = Path(__file__).parent / "results" / "explicit_drape_convergence.json"
#: The drape reference of tests/reference/ (mass scale 0.0003, selective mass, safety 0.9),
#: read from its files, not re-run.
REFERENCE = "reference"
#: Explicit members compared with the implicit run at their mass scale.
BASES = {
    REFERENCE,
    "ms1-lumped",
    "ms0.1-selective",
    "ms0.01-selective",
    "ms0.003-selective",
    "ms0.001-selective",
    "ms0.0003-selective",
}
#: Variant -> the member it varies (time step, mass model).
VARIANTS = {"ms0.01-selective-dt/2": "ms0.01-selective", "ms0.01-lumped": "ms0.01-selective"}


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def _reference_bending() -> float:
    """The reference's ``medium.bending_stiffness`` (lbf·in; 0 when it has none)."""
    ref = next(iter(DRAPE_REFERENCES.values()))
    return float(ref.case.get("medium.bending_stiffness", 0.0))


def members(to: float, bending: float = 0.0) -> dict[str, tuple[str, list[str]]]:
    def _sets(to: float, ms: float, extra=()):
        return [
            "mesh.cell=0.5",
            f"loading.max_penetration={to}",
            f"loading.output_levels=[{to / 2:g}]",
            f"loading.mass_scale={ms}",
            *([f"medium.bending_stiffness={bending:g}"] if bending > 0 else []),
            *extra,
        ]

    sel = ["explicit.mass=selective"]
    out = {
        "ms0.01-selective": ("explicit", _sets(to, 0.01, sel)),
        "ms0.01-selective-dt/2": ("explicit", _sets(to, 0.01, [*sel, "explicit.safety=0.45"])),
        "ms0.003-selective": ("explicit", _sets(to, 0.003, sel)),
        "ms0.0003-selective": ("explicit", _sets(to, 0.0003, sel)),
        "ms0.001-selective": ("explicit", _sets(to, 0.001, sel)),
        "ms0.1-selective": ("explicit", _sets(to, 0.1, sel)),
        "ms1-lumped": ("explicit", _sets(to, 1.0)),
        "ms0.01-lumped": ("explicit", _sets(min(to, 0.1), 0.01)),
    }
    for ms in (1.0, 0.1, 0.01, 0.003, 0.001, 0.0003, 0.0001):
        # the symmetry free, as the explicit runs' (the records predate its default)
        free = ["solver.impose_symmetry=false"]
        out[f"implicit-ms{ms:g}"] = ("implicit", _sets(to, ms, free))
        fine = ["loading.max_step=0.0025", "loading.initial_step=0.0025", *free]
        out[f"implicit-ms{ms:g}-fine"] = ("implicit", _sets(to, ms, fine))
    return out


def run_member(kind: str, sets: list[str]) -> dict:
    case = load_case("drape", overrides=sets)
    levels = sorted({case.loading.output_levels[0], case.loading.max_penetration})
    shapes = {}
    t0 = time.perf_counter()
    if kind == "explicit":
        run = ExplicitDrape(case, comm)
        drape = run.drape

        def on_step(row, milestone):
            for lv in levels:
                if abs(row["penetration"] - lv) < 1e-9:
                    shapes[lv] = node_table(*drape.gathered_nodes())

        out = run.run(on_step=on_step)
        last = out.history[-1]
        extra = {
            "time_steps": out.steps,
            "time_step_s": out.dt,
            "stable": out.stable,
            "kinetic_over_internal_end": last["kinetic_ratio"],
            "max_energy_balance_error": out.max_balance_error,
        }
    else:
        run = Drape(case, comm)

        def on_step(row, milestone, newton):
            for lv in levels:
                if abs(row["penetration"] - lv) < 1e-9:
                    shapes[lv] = node_table(*run.gathered_nodes())

        out = run.run(on_step=on_step)
        last = out.history[-1]
        extra = {
            "steps": out.steps,
            "newton_iterations": out.newton_iterations,
            "dissipated_over_punch_work_end": last["dissipated_energy"] / last["punch_work"],
        }
    wall = time.perf_counter() - t0
    return {
        "kind": kind,
        "overrides": sets,
        "status": out.status,
        "wall_time_s": wall,
        "final_punch_force_lbf": last["punch_force"],
        "final_punch_work_lbf_in": last["punch_work"],
        "kinetic_over_punch_work_end": last["kinetic_energy"] / last["punch_work"],
        **extra,
        "_history": out.history,
        "_shapes": shapes,
    }


def _explicit_cols(history):
    return {
        k: [r[k] for r in history] for k in ("penetration", "mean_punch_force", "pole_half_angle")
    }


def _scale(rec: dict) -> float:
    return next(float(o.split("=")[1]) for o in rec["overrides"] if "mass_scale" in o)


def _reference_record() -> dict:
    """The reference files as a member (history columns, shapes)."""
    name = next(iter(DRAPE_REFERENCES))
    path = REFERENCE_DIR / f"{name}.csv"
    cols, prov = read_drape_reference(path)
    n = len(cols["penetration"])
    return {
        "kind": "explicit",
        "overrides": DRAPE_REFERENCES[name].overrides(explicit=True),
        "status": prov["status"],
        "file": str(path.relative_to(REFERENCE_DIR.parents[1])),
        "date": prov["date"],
        "time_steps": prov["time_steps"],
        "time_step_s": prov["time_step_s"],
        "wall_time_s": prov["wall_time_s"],
        "final_punch_work_lbf_in": float(cols["punch_work"][-1]),
        "kinetic_over_punch_work_end": float(cols["kinetic_energy"][-1] / cols["punch_work"][-1]),
        "kinetic_over_internal_end": float(cols["kinetic_ratio"][-1]),
        "max_energy_balance_error": prov["max_energy_balance_error"],
        "_history": [{k: float(v[i]) for k, v in cols.items()} for i in range(n)],
        "_shapes": read_shape(shape_path(path)),
    }


def _explicit_pair(rec: dict, base: dict) -> dict:
    """Two explicit runs on the same rows (every 0.005 in): relative L2 of the mean punch
    force over the common rows, largest pole-angle difference, largest nodal distance
    over the penetration at the common shape levels."""
    a, b = _explicit_cols(rec["_history"]), _explicit_cols(base["_history"])
    n = min(len(a["penetration"]), len(b["penetration"]))
    fa, fb = np.array(a["mean_punch_force"][:n]), np.array(b["mean_punch_force"][:n])
    if not np.allclose(a["penetration"][:n], b["penetration"][:n]):
        raise ValueError("the two runs' rows differ")
    shape = {
        f"{lv:g}": float(
            np.linalg.norm(rec["_shapes"][lv][1] - base["_shapes"][lv][1], axis=1).max() / lv
        )
        for lv in rec["_shapes"]
        if lv in base["_shapes"]
    }
    return {
        "common_end_in": float(a["penetration"][n - 1]),
        "mean_force_rel_l2": float(np.linalg.norm(fa - fb) / np.linalg.norm(fb)),
        "angle_max_diff_deg": float(
            np.abs(np.array(a["pole_half_angle"][:n]) - b["pole_half_angle"][:n]).max()
        ),
        "shape_max_distance_over_penetration": shape,
    }


def _cache_file(cache: Path, name: str) -> Path:
    return cache / (name.replace("/", "_") + ".pkl")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--to", type=float, default=0.2, help="punch travel, in")
    p.add_argument("--only", action="append", help="members to run (default all)")
    p.add_argument(
        "--bending",
        type=float,
        default=_reference_bending(),
        help="medium.bending_stiffness of every member, lbf·in (default: the reference's; "
        "the comparisons with the reference mean something only then)",
    )
    p.add_argument(
        "--cache",
        type=Path,
        default=Path(os.environ.get("TMPDIR", "/tmp")) / "explicit_drape_convergence",
        help="where each member's raw result is kept (members found there are not re-run; "
        "the comparisons use every member there)",
    )
    args = p.parse_args(argv)
    all_members = members(args.to, args.bending)
    names = args.only or list(all_members)
    cache = args.cache / (f"to{args.to:g}" + (f"-D{args.bending:g}" if args.bending else ""))
    cache.mkdir(parents=True, exist_ok=True)
    for name in names:
        f = _cache_file(cache, name)
        if f.is_file():
            continue
        kind, sets = all_members[name]
        say(f"{name}: {kind} {' '.join(sets)}")
        rec = run_member(kind, sets)
        say(f"  {rec['status']} in {rec['wall_time_s']:.1f} s")
        if comm.rank == 0:
            f.write_bytes(pickle.dumps(rec))
    comm.barrier()
    done = {
        n: pickle.loads(_cache_file(cache, n).read_bytes())
        for n in all_members
        if _cache_file(cache, n).is_file()
    }
    done[REFERENCE] = _reference_record()
    # comparisons: every explicit member against the reference; the step and mass-model
    # variants against their base; every implicit member against the explicit run (or
    # the reference) at its mass scale
    ref = done[REFERENCE]
    key = f"cell 1/2, to {args.to:g} in" + (
        f", bending stiffness {args.bending:g} lbf·in" if args.bending else ""
    )
    results = json.loads(RESULTS.read_text()) if RESULTS.is_file() else {}
    section = results.setdefault(key, {})
    by_scale = {_scale(r): r for n, r in done.items() if r["kind"] == "explicit" and n in BASES}
    for name, rec in done.items():
        row = {k: v for k, v in rec.items() if not k.startswith("_")}
        if rec["kind"] == "explicit":
            if name != REFERENCE:
                row["against_reference"] = _explicit_pair(rec, ref)
            if name in VARIANTS and VARIANTS[name] in done:
                row["against_" + VARIANTS[name]] = _explicit_pair(rec, done[VARIANTS[name]])
        exp = by_scale.get(_scale(rec))
        if rec["kind"] == "implicit" and exp is not None:
            c = compare_drape(
                rec["_history"], _explicit_cols(exp["_history"]), rec["_shapes"], exp["_shapes"]
            )
            row["against_explicit_at_its_mass_scale"] = c.as_dict()
        section[name] = row
        say(name, json.dumps({k: v for k, v in row.items() if k != "overrides"}, default=str))
    section["_meta"] = {
        "command": "benchmarks/explicit_drape_convergence.py",
        "reference": REFERENCE,
        "reference_bending_stiffness_lbf_in": _reference_bending(),
        "bending_stiffness_lbf_in": args.bending,
        "mpi_ranks": comm.size,
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "note": "wall times on a contended 2-core machine (other jobs running)",
    }
    if comm.rank == 0:
        RESULTS.parent.mkdir(exist_ok=True)
        RESULTS.write_text(json.dumps(results, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
