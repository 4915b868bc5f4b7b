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
# Run it with `.venv/bin/python demos/drape.py` for the thesis case (cell 1/6 in, the
# punch to 2.5 in: long — `benchmarks/drape.py` measured 0.82 in in 600 s on these
# machines) or with `PREFORM_DEMO_REDUCED=1` (or `PREFORM_DEMO_CELL` set, as the tests
# do) for the reduced drape of CI: cell 1/2 in (256 + 256 elements), the punch to 0.2 in.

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
case = dp.build_case("drape", settings)
if MPI.COMM_WORLD.rank == 0:
    m, t = case.mesh, case.tools
    print(f"blank {m.length:g} x {m.width:g} in, cell {m.cell:.4g} in, +-{m.fiber_angle:g} deg")
    print(f"punch radius {t.punch_radius:g} in, holder opening {t.holder_opening:g} in, "
          f"to {case.loading.max_penetration:g} in")  # fmt: skip

# %% [markdown]
# ## How the implicit drape gets through
#
# A flat net of trusses and a soft membrane has no stiffness out of its plane, and dry
# tows buckle under any compression: a plain static Newton solve stalls within the first
# quarter inch. The case (`dolfinx_preform/cases/drape.py`) therefore
#
# * lets the tows go **slack** in compression (`tows.compression_ratio = 0`) through a
#   C¹ ramp over `tows.slack_strain` (a jump would make Newton cycle);
# * adds **backward-Euler inertia** with the preform's own lumped mass, the punch moving
#   at `loading.punch_speed`: every step's Jacobian is regular, and the kinetic and
#   dissipated energies are recorded against the punch work so the quasi-static claim
#   can be checked;
# * predicts the first step as a pyramid lifted inside the opening;
# * holds the rigid in-plane motions, free with a frictionless holder, by exact
#   **symmetry constraints** (the centre node, the diagonal through it) that the
#   symmetric solution satisfies anyway;
# * contacts the punch and the plates through nodal **penalties**.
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
#   While the blank starts to move they are large (the reduced run's 0.2 in is still in
#   that start-up: about half the punch work is kinetic there); on the thesis mesh they
#   fell to about 3 % each by 0.8 in (`benchmarks/results/drape.json`);
# * `drape.png` (oblique and top renders coloured by shear angle), `shear_map.png`
#   (shear angle over the undeformed blank) and `curves.png` (punch force, draw-in,
#   energies against the punch travel).

# %%
if MPI.COMM_WORLD.rank == 0:
    s = run.summary
    print(f"status: {run.status} ({run.reason})")
    print(" penetration (in)  punch force (lbf)  pole half angle  max shear  max tow strain")
    for r in run.records:
        print(f"  {r['penetration']:14.4f}  {r['punch_force']:17.4g}  {r['pole_half_angle']:15.3f}"
              f"  {r['max_shear_angle']:9.3f}  {r['max_tow_strain']:14.3g}")  # fmt: skip
    print(f"deepest tool penetration {s['max_tool_penetration']:.3g} in "
          f"(below the tow thickness: {s['penetration_below_tow_thickness']})")  # fmt: skip
    print(f"kinetic / dissipated energy share of the punch work at the end: "
          f"{s['kinetic_energy_share']:.3f} / {s['dissipated_energy_share']:.3f}")  # fmt: skip
    renders = [p.name for p in sorted(run.directory.glob("*.png"))]
    print(f"renders: {', '.join(renders)} in {run.directory}")
    print(f"fields for ParaView: {', '.join(str(p) for p in run.fields.values())}")
