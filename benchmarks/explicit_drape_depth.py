"""Benchmark: the implicit drape against the explicit one over the whole punch travel.

    .venv/bin/python benchmarks/explicit_drape_depth.py [--setup thesis_holder|clamped]
        [--cell 1/2] [--mass-scale 0.01] [--to 2.5] [--work DIR] [--reuse]

Issue 4 asks to compare the implicit drape with the explicit solver's. CI does that on a
shallow drape (cell 1/2 in to 0.2 in, ``tests/regression/test_explicit_drape.py``). This
benchmark does it over the whole travel. It runs ``preform run drape`` twice on the same
case, once implicitly and once with ``--solver explicit`` (selective tow mass), into
``WORK/KEY/implicit`` and ``WORK/KEY/explicit`` (WORK defaults to
``results/explicit_drape_depth``, which is not committed). ``--reuse`` reads finished
runs back instead of running them again. Both runs use the same mass
(``loading.mass_scale``) and punch speed, so they solve the same dynamic problem; they
differ only in the time integration.

The set-ups (``SETUPS``) share the thesis shells' bending stiffness (3.4e-6 lbf·in),
tows that keep EA in compression (the thesis' trusses), and the run going on once the
blank's edge enters the holder opening:

* ``thesis_holder``: the thesis' holder, frictionless and with zero gap;
* ``clamped``: the README's thesis command (0.05 psi, friction 0.3 stick-slip, stall 4)
  without the imposed symmetry (the explicit run cannot tie node pairs).

The comparison, per output level and over the travel:

* the mean punch force over bins of ``--bin`` in (ΔW / Δd, W the punch work in each
  history; the explicit contact force chatters from one time step to the next), and its
  relative L2 difference over the range both runs reached;
* the shape: the largest and the rms distance between the two runs' cell corners
  (``levels.npz``), over the penetration;
* the draw-in of the edge midpoints and corners, the holder margin, the largest
  wrinkling indicator on the free blank, the flank's crests along Y = ``--y``
  (:func:`~dolfinx_preform.post.wrinkles.crest_profile`), the kinetic energy's share of
  the punch work, the status and the depth reached.

Results merge into ``benchmarks/results/explicit_drape_depth.json``, keyed by set-up,
cell and mass scale. Units: in, lbf, s, lbf·in, degrees.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np

from dolfinx_preform.post.wrinkles import crest_profile, read_levels_so_far
from dolfinx_preform.results import read_history

ROOT = Path(__file__).resolve().parent
OUT = ROOT / "results" / "explicit_drape_depth.json"
PREFORM = Path(sys.executable).parent / "preform"

#: case overrides of each set-up (the mesh, depth and mass scale come from the options)
COMMON = [
    "medium.bending_stiffness=3.4e-6",
    "tows.compression_ratio=1",
    "loading.stop_at_opening=false",
]
SETUPS = {
    "thesis_holder": COMMON,
    "clamped": [
        *COMMON,
        "tools.friction=0.3",
        "tools.holder_pressure=0.05",
        "solver.stall_iterations=4",
    ],
}
#: the implicit run's own settings: steps down to 1e-6 in (the default 1e-4 in stops the
#: clamped run at mass scale 0.01 at 2.088 in, where the edge midpoints snap 0.14 in
#: inwards within 0.004 in of punch travel; with 1e-6 it goes through on steps of 4e-5 in)
#: and the symmetry free, as the explicit run's (and as the records were measured before
#: the implicit drape imposed it by default, session 17)
IMPLICIT_ONLY = ["loading.min_step=1e-6", "solver.impose_symmetry=false"]
#: penetrations (in) the table reports the force and draw-in at
TABLE = (0.25, 0.5, 1.0, 1.5, 2.0, 2.25, 2.5)


def _run(kind: str, sets: list[str], out: Path, reuse: bool) -> dict:
    """The run's summary.json; with ``reuse``, a run found in ``out`` is read back, and
    one still going (or stopped: a history but no summary) is compared as far as it got
    (status ``partial``)."""
    summary = out / "summary.json"
    if reuse and (summary.is_file() or (out / "history.csv").is_file()):
        print(f"{kind}: reusing {out}")
    else:
        argv = [str(PREFORM), "run", "drape", "--out", str(out), "--quiet"]
        if kind == "explicit":
            argv += ["--solver", "explicit"]
        for s in sets:
            argv += ["--set", s]
        print(" ".join(argv), flush=True)
        subprocess.run(argv, check=False)
    if not summary.is_file():
        return {"status": "partial", "reason": "no summary.json: running or stopped"}
    return json.loads(summary.read_text())


def _binned_force(h: dict, edges: np.ndarray) -> np.ndarray:
    """Mean punch force (lbf) over each bin: ΔW / Δd from the punch work's history (the
    work linear between rows, 0 at 0)."""
    d = np.concatenate([[0.0], np.asarray(h["penetration"], float)])
    w = np.concatenate([[0.0], np.asarray(h["punch_work"], float)])
    wb = np.interp(edges, d, w)
    return np.diff(wb) / np.diff(edges)


def _at(h: dict, col: str, d: float) -> float | None:
    pen = np.asarray(h["penetration"], float)
    if not len(pen) or d > pen[-1] + 1e-9:
        return None
    return float(np.interp(d, pen, np.asarray(h[col], float)))


def compare(imp_dir: Path, exp_dir: Path, bin_width: float, lines: list[float]) -> dict:
    hi, he = read_history(imp_dir / "history.csv"), read_history(exp_dir / "history.csv")
    reach = min(float(hi["penetration"][-1]), float(he["penetration"][-1]))
    n = int(np.floor(reach / bin_width + 1e-9))
    edges = bin_width * np.arange(n + 1)
    fi, fe = _binned_force(hi, edges), _binned_force(he, edges)
    l2 = float(np.linalg.norm(fi - fe) / np.linalg.norm(fe)) if n else None
    table = {}
    for d in TABLE:
        if d > reach + 1e-9:
            continue
        k = min(max(int(np.ceil(d / bin_width - 1e-9)) - 1, 0), n - 1)
        table[f"{d:g}"] = {
            "mean_force_bin": [float(edges[k]), float(edges[k + 1])],
            "mean_force": {"implicit": float(fi[k]), "explicit": float(fe[k])},
            **{
                col: {"implicit": _at(hi, col, d), "explicit": _at(he, col, d)}
                for col in ("drawin_edge", "drawin_corner_tow", "holder_margin", "wrinkling")
            },
            "kinetic_share": {
                "implicit": _share(hi, d),
                "explicit": _share(he, d),
            },
        }
    shapes = {}
    li, le = read_levels_so_far(imp_dir)[0], read_levels_so_far(exp_dir)[0]
    for i, d in enumerate(li["penetration"]):
        j = np.flatnonzero(np.abs(le["penetration"] - d) < 1e-9)
        if not len(j):
            continue
        xi, xe = li["x"][i], le["x"][j[0]]
        dist = np.linalg.norm(xi - xe, axis=-1)
        entry = {
            "max_distance_over_penetration": float(dist.max() / d),
            "rms_distance_over_penetration": float(np.sqrt((dist**2).mean()) / d),
        }
        for name, lv, k in (("implicit", li, i), ("explicit", le, j[0])):
            w = np.asarray(lv["wrinkling"][k], float)
            entry[name] = {
                "max_wrinkling_deg": float(np.nanmax(w)) if np.isfinite(w).any() else None,
                "crests": [_crests(lv["X"][k], lv["x"][k], y) for y in lines],
            }
        shapes[f"{d:g}"] = entry
    return {
        "reached": {"implicit": reach_of(hi), "explicit": reach_of(he)},
        "common_range": reach,
        "bin_width": bin_width,
        "force_relative_l2": l2,
        "levels": table,
        "shapes": shapes,
    }


def reach_of(h: dict) -> float:
    return float(h["penetration"][-1])


def _share(h: dict, d: float) -> float | None:
    k, w = _at(h, "kinetic_energy", d), _at(h, "punch_work", d)
    return None if k is None or not w else k / w


def _crests(X, x, y: float) -> dict:
    c = crest_profile(X, x, y)
    return {k: c[k] for k in ("y", "spacing", "amplitude", "rms")} | {"crests": len(c["crests"])}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--setup", choices=sorted(SETUPS), default="thesis_holder")
    p.add_argument("--cell", default="1/2", help="shell size, in (a fraction is fine)")
    p.add_argument("--mass-scale", type=float, default=0.01)
    p.add_argument("--to", type=float, default=2.5, help="punch travel, in")
    p.add_argument("--bin", type=float, default=0.05, help="force bin width, in")
    p.add_argument("--y", type=float, nargs="+", default=[1.25], help="crest lines, in")
    p.add_argument("--work", type=Path, default=ROOT.parent / "results" / "explicit_drape_depth")
    p.add_argument("--reuse", action="store_true", help="read finished runs back")
    args = p.parse_args()
    cell = float(Fraction(args.cell))
    key = f"{args.setup}_cell_{args.cell.replace('/', '_')}_mass_{args.mass_scale:g}"
    work = args.work / key
    sets = [
        *SETUPS[args.setup],
        f"mesh.cell={cell!r}",
        f"loading.max_penetration={args.to:g}",
        f"loading.mass_scale={args.mass_scale:g}",
    ]
    s_imp = _run("implicit", [*sets, *IMPLICIT_ONLY], work / "implicit", args.reuse)
    s_exp = _run("explicit", [*sets, "explicit.mass=selective"], work / "explicit", args.reuse)
    rec = {
        "setup": args.setup,
        "case_overrides": sets,
        "implicit_overrides": IMPLICIT_ONLY,
        "explicit_overrides": ["explicit.mass=selective"],
        "status": {"implicit": s_imp["status"], "explicit": s_exp["status"]},
        "reason": {"implicit": s_imp.get("reason"), "explicit": s_exp.get("reason")},
        "edge_entered_opening_at": {
            "implicit": s_imp.get("edge_entered_opening_at"),
            "explicit": s_exp.get("edge_entered_opening_at"),
        },
        **{
            k: {"implicit": s_imp.get(k), "explicit": s_exp.get(k)}
            for k in ("symmetry_errors", "max_wrinkling", "dissipated_energy_share")
        },
        "implicit_steps": s_imp.get("steps"),
        "implicit_newton_iterations": s_imp.get("newton_iterations"),
        "explicit_time_steps": s_exp.get("explicit", {}).get("time_steps"),
        # the integrator's own balance W = U + K + D − R, relative (O(dt²) while stable)
        "explicit_max_energy_balance_error": s_exp.get("explicit", {}).get(
            "max_energy_balance_error"
        ),
        "wall_time_s": {"implicit": s_imp.get("wall_time"), "explicit": s_exp.get("wall_time")},
        **compare(work / "implicit", work / "explicit", args.bin, args.y),
    }
    data = json.loads(OUT.read_text()) if OUT.exists() else {}
    data[key] = rec
    OUT.write_text(json.dumps(data, indent=1) + "\n")
    print(json.dumps({k: rec[k] for k in ("status", "reached", "force_relative_l2")}, indent=1))
    for d, row in rec["levels"].items():
        mf = row["mean_force"]
        print(
            f"{d} in: mean force {mf['implicit']:.4g} / {mf['explicit']:.4g} lbf, draw-in edge "
            f"{row['drawin_edge']['implicit']:.3f} / {row['drawin_edge']['explicit']:.3f} in"
        )
    for d, sh in rec["shapes"].items():
        print(
            f"{d} in: shape {sh['max_distance_over_penetration']:.3%} (max) "
            f"{sh['rms_distance_over_penetration']:.3%} (rms); wrinkling "
            f"{sh['implicit']['max_wrinkling_deg']} / {sh['explicit']['max_wrinkling_deg']}"
        )


if __name__ == "__main__":
    main()
