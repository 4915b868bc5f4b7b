# %% [markdown]
# # Why the checkerboard: the thesis' unit-cell study, rerun
#
# Before settling on the checkerboard the thesis tried other ways of meshing a woven
# preform with trusses (tows) and membrane shells (§2.4, results in §3.4). Its figures
# are lost, so the meshes here are documented reconstructions of its prose
# (`dolfinx_preform.geometry.unit_cells`, every assumption listed there):
#
# * **rack-edge pinned** (§2.4.1): rhombus shells with the tows along their sides, the
#   tows sharing a node at every crossing (no sliding), serrated "rack" edges. The
#   shells are a Mooney–Rivlin membrane whose constants the thesis tuned until a ±50°,
#   8 × 4 in preform jammed at an 18° half fiber angle;
# * **tongue and groove** (§2.4.3): 4 lines + 4 quads per unit cell, tow segments two
#   quad diagonals long, no two tows sharing a node; the thesis saw a cyclic,
#   non-uniform ε_xx along y and abandoned it;
# * **checkerboard** (§2.4.4): the final model, the one the rest of this package runs.
#
# All three are pulled like the bias-extension test: every node fixed out of plane, the
# clamped ends fixed transversely and pulled apart. Units: inch, lbf, s, psi; degrees.
#
# Run it with `.venv/bin/python demos/unit_cell_study.py` (the thesis' sizes, about
# 30 s) or with `PREFORM_DEMO_REDUCED=1` (or `PREFORM_DEMO_CELL` set, as the tests do)
# for the CI sizes.

# %%
import contextlib
import json
import os
import tempfile
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
from mpi4py import MPI

from dolfinx_preform.cases.unit_cell_study import plot_study, run_study, study_sizes
from dolfinx_preform.materials.mooney_rivlin import THESIS_TUNED

comm = MPI.COMM_WORLD
reduced = bool(os.environ.get("PREFORM_DEMO_REDUCED") or os.environ.get("PREFORM_DEMO_CELL"))
sizes = study_sizes(reduced)
if comm.rank == 0:
    p = sizes.pinned
    print(f"pinned: {p.length:g} x {p.width:g} in, {p.nx} x {p.ny} rhombus rows, "
          f"theta0 = {p.fiber_angle:.2f} deg")  # fmt: skip
    t = sizes.tongue_groove
    print(f"tongue and groove / checkerboard: {t.length:g} x {t.width:g} in, cell {t.hx:.4g} in")
    print(f"Mooney-Rivlin constants (psi): C10 {THESIS_TUNED.C10:.4g}, C01 {THESIS_TUNED.C01:.4g}, "
          f"C30 {THESIS_TUNED.C30:g}")  # fmt: skip

# %% [markdown]
# ## The runs
#
# One call runs the three models with the package's implicit load loop (Newton with
# MUMPS, adaptive steps, a step counts only if every quad stays convex): the pinned
# preform to 40 % elongation (the thesis shows it at 40 %), the other two to 10 %.

# %%
result = run_study(reduced, comm, THESIS_TUNED, progress=lambda m: print(f"running {m}"))

# %% [markdown]
# ## The pinned model jams
#
# The thesis describes its curve as two straight lines — inter-tow friction, then
# post-jamming stiffness — joined by a stiffening part. The study takes the **knee**,
# where straight lines fitted to the first and the last fifth of the force–elongation
# curve meet, as the jamming point, and reads the centre half fiber angle there. The
# thesis: jamming at 18°, starting "at around 30 % overall elongation".

# %%
pin = result["rack_edge_pinned"]
jam = pin["jamming"]
if comm.rank == 0:
    print(f"status: {pin['status']} ({pin['reason']})")
    print(f"rack-edge pinned: knee at {100 * jam['knee_elongation']:.1f} % elongation, centre "
          f"half angle {jam['knee_half_angle']:.2f} deg; stiffness after/before "
          f"x{jam['stiffness_ratio']:.3g}")  # fmt: skip
    print(" elongation  force (lbf)  centre half angle (deg)")
    h = pin["history"]
    for e, f, a in zip(h["elongation"], h["force"], h["center_half_angle"], strict=True):
        print(f"  {100 * e:6.2f} %  {f:11.4g}  {a:10.2f}")

# %% [markdown]
# The knee falls near the thesis' 18° and 30 %. The angle does not stop there, though:
# past the knee the pinned net of nearly inextensible tows carries thousands of lbf and
# the centre keeps closing, more slowly (about 14° at 40 % on the full-size mesh). The
# Mooney–Rivlin law stiffens gradually rather than at a threshold (its tangent is ten
# times the initial one already at about 11 %, the `stiffening_*` entries), and its
# constants are hard to relate to a test — the thesis' own complaint: "the material
# model needs to be simple ... with varying very few material parameters".

# %% [markdown]
# ## Tongue and groove against the checkerboard: ε_xx along y
#
# ε_xx = ln λx at each quad's centre, at 10 % elongation, in the central box
# |x − L/2| ≤ W/4, |y − W/2| ≤ W/4 (inside the zone of pure shear, where it should be
# uniform). *Spread*: the range of ε_xx along y within a column over the mean;
# *alternation*: the correlation of neighbouring columns' profiles (−1: they vary in
# opposite senses, the thesis' Fig. 42).

# %%
if comm.rank == 0:
    for key in ("tongue_groove", "checkerboard"):
        r = result[key]
        m = r["eps_xx"]
        print(f"status: {r['status']} ({key.replace('_', ' ')})")
        print(f"  {r['counts']['shells']} shells, {r['counts']['trusses']} trusses; "
              f"mean eps_xx {m['mean_eps_xx']:.4f}, "
              f"column spread {100 * m['column_spread']:.2f} %, "
              f"oscillation {m['oscillation']:.3f}, "
              f"alternation {m['column_alternation']:.3f}")  # fmt: skip

# %% [markdown]
# The tongue and groove's columns bend their ε_xx profiles in opposite senses, one
# column to the next, reversing about the middle of the specimen: the thesis' "cyclic
# non-uniform mode", from the segments that pass over a node of the other tow without
# being attached to it. The checkerboard, symmetric about its tows, strains uniformly.

# %%
out_dir = Path(os.environ.get("PREFORM_DEMO_OUT") or tempfile.mkdtemp(prefix="unit-cells-"))
if comm.rank == 0:
    out_dir.mkdir(parents=True, exist_ok=True)
    plot_study(result, out_dir / "unit_cells.png")
    (out_dir / "unit_cells.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"plot and numbers in {out_dir}")
