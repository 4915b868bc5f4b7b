# %% [markdown]
# # Draping a ±45° preform over a hemisphere, implicitly
#
# The thesis' forming demonstration (§3.5–3.6, BRIEF §4): an 8 × 8 in checkerboard
# blank — tows as 2-node trusses on the diagonals of every other quad, the gaps a
# fictitious membrane with the tri-linear jamming law — lies between two square holder
# plates (10 × 10 in, a 6 × 6 in opening) that hold it only vertically, so it can slide
# in; a rigid sphere of radius 2 in rises into it. The thesis ran this only explicitly
# (LS-DYNA) and reports a pyramid-like shape with a rounded top, symmetric about the
# punch axis, no wrinkles, uniform scissoring on the slanted faces, and tows at the top
# still at 90°.
#
# Units: inch, lbf, s, psi; angles in degrees.
#
# Run it with `.venv/bin/python demos/drape.py` for the thesis mesh (cell 1/6 in, the
# punch to 2.5 in; 274 s serially on a quiet 2-core machine, the record in
# `benchmarks/results/drape_runs/` is
# `thesis_0.05psi_symmetric_eliminated_csr_smoothing_2.5e-5_lagged_bending_step_limit_1e-4.json`),
# or with `PREFORM_DEMO_REDUCED=1` (or `PREFORM_DEMO_CELL` set, as the tests do) for
# the reduced drape of CI: cell 1/2 in (256 + 256 elements), the punch to 0.2 in. Both
# use the case file `demos/drape_clamped.toml` (the README's faster thesis command): the
# drape's defaults take the brief's frictionless holder literally, and on the thesis mesh
# that holder lets the blank's edge into the opening at 1.757 in with the default elements
# (docs/drape.md, "The thesis case as given").

# %%
import contextlib
import os
import tempfile
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
from mpi4py import MPI

import dolfinx_preform as dp

reduced = bool(os.environ.get("PREFORM_DEMO_REDUCED") or os.environ.get("PREFORM_DEMO_CELL"))
settings = (
    {"mesh.cell": "1/2", "loading.max_penetration": 0.2, "loading.output_levels": [0.1]}
    if reduced
    else {}
)
CASE_FILE = Path(__file__).resolve().parent / "drape_clamped.toml"
case = dp.build_case("drape", settings, config=CASE_FILE)
if MPI.COMM_WORLD.rank == 0:
    m, t = case.mesh, case.tools
    print(f"blank {m.length:g} x {m.width:g} in, cell {m.cell:.4g} in, +-{m.fiber_angle:g} deg")
    print(f"punch radius {t.punch_radius:g} in, holder opening {t.holder_opening:g} in, "
          f"to {case.loading.max_penetration:g} in")  # fmt: skip

# %% [markdown]
# ## How the implicit drape gets through
#
# A flat net of trusses and a soft membrane has no stiffness out of its plane: a plain
# static Newton solve stalls within the first quarter inch. The case
# (`dolfinx_preform/cases/drape.py`, keys in `demos/drape_clamped.toml`) therefore
#
# * gives the blank the thesis' own elements: the LS-DYNA shells' bending stiffness
#   (`medium.bending_stiffness = 3.4e-6` lbf·in, E t³ / 12 at stage 1) and trusses that
#   carry compression (`tows.compression_ratio = 1`);
# * adds **backward-Euler inertia** with the preform's own lumped mass, the punch moving
#   at `loading.punch_speed`: every step's Jacobian is regular, and the kinetic and
#   dissipated energies are recorded against the punch work so the quasi-static claim
#   can be checked;
# * predicts the first step as a pyramid lifted inside the opening, and each later one
#   from the last velocity;
# * presses the plates onto the blank with 0.05 psi and friction 0.3
#   (`tools.holder_pressure`, `tools.friction`). The frictionless zero-gap holder of the
#   brief lets the edge into the opening at 1.780 in on the thesis mesh with this case's
#   elements and solver keys (1.757 in with the defaults'), and the blank is then pulled
#   through;
# * solves for the displacements the two diagonal mirrors keep
#   (`solver.impose_symmetry`): the solution stays on the symmetric branch exactly, and the
#   blank's rigid in-plane motions are gone;
# * contacts the punch and the plates through nodal **penalties**. Newton's updates are
#   limited at the tools (`solver.contact_step_limit`), and an attempt that stalls is
#   given up after 4 iterations (`solver.stall_iterations`).
#
# The run goes through the public API: `dp.run` writes the run directory and returns a
# `Run` read back from it.

# %%
out_dir = Path(os.environ.get("PREFORM_DEMO_OUT") or tempfile.mkdtemp(prefix="drape-demo-"))
run = dp.run(case, out_dir / "drape")

# %% [markdown]
# ## What to look at
#
# * `pole_half_angle`: the tows over the pole stay at ±45° (90° between them), as the
#   thesis saw;
# * `max_shear_angle`: the scissoring, which grows on the slanted faces;
# * `max_tow_strain`: the tows stay practically inextensible (below 1e-3);
# * `max_tool_penetration` below the tow thickness (0.016 in): the penalty is stiff
#   enough;
# * the kinetic and dissipated energy shares of the punch work: the quasi-static check.
#   The reduced run ends at 0.9 % each at 0.2 in. The thesis-mesh run ends at 0.1 %
#   kinetic and 1.5 % dissipated at 2.5 in;
# * `wrinkling` (deg, README "The wrinkling indicator"): the flank wrinkles on the thesis
#   mesh, with the indicator at 38.6° at 2.25 in, where the thesis reports none;
# * `drape.png` (oblique and top renders coloured by shear angle), `shear_map.png`
#   (shear angle over the undeformed blank) and `curves.png` (punch force, draw-in,
#   energies against the punch travel).

# %%
if MPI.COMM_WORLD.rank == 0:
    s = run.summary
    print(f"status: {run.status} ({run.reason})")
    print(f"{len(run.records)} steps; at the output levels:")
    print(" penetration (in)  punch force (lbf)  pole half angle  max shear  max tow strain")
    levels = case.loading.levels()
    for r in run.records:
        if not any(abs(r["penetration"] - level) < 1e-9 for level in levels):
            continue
        print(f"  {r['penetration']:14.4f}  {r['punch_force']:17.4g}  {r['pole_half_angle']:15.3f}"
              f"  {r['max_shear_angle']:9.3f}  {r['max_tow_strain']:14.3g}")  # fmt: skip
    print(f"deepest tool penetration {s['max_tool_penetration']:.3g} in "
          f"(below the tow thickness: {s['penetration_below_tow_thickness']})")  # fmt: skip
    print(f"kinetic / dissipated energy share of the punch work at the end: "
          f"{s['kinetic_energy_share']:.3f} / {s['dissipated_energy_share']:.3f}")  # fmt: skip
    renders = [p.name for p in sorted(run.directory.glob("*.png"))]
    print(f"renders: {', '.join(renders)} in {run.directory}")
    print(f"fields for ParaView: {', '.join(str(p) for p in run.fields.values())}")
