# %% [markdown]
# # Bias extension of a ±45° plain-weave preform, implicitly
#
# The thesis' uniaxial test (BRIEF §4): a 16 × 8 in checkerboard preform — tows as
# 2-node trusses on the diagonals of every other quad, the gaps between them a
# fictitious membrane with the tri-linear jamming law — clamped at its short ends and
# pulled apart. This demo runs it through the Python API and compares the centre fiber
# angle with the ideal pin-jointed net, which locks at 20.7 %.
#
# What it emphasises: a case is a validated model (``load_case``) that any key of can
# be overridden; the run stops by itself at the discrete model's kinematic limit.
# Units: inch, lbf, s, psi; angles in degrees.
#
# Run it with ``.venv/bin/python demos/bias_extension.py`` (the thesis mesh) or, as the
# tests do, with ``PREFORM_DEMO_CELL=2/3`` for a coarse mesh.

# %%
import contextlib
import os
import tempfile

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
from mpi4py import MPI

from dolfinx_preform.cases.runner import run_case
from dolfinx_preform.config import load_case
from dolfinx_preform.post.theory import pin_jointed_half_angle

cell = os.environ.get("PREFORM_DEMO_CELL", "1/6")
case = load_case("bias-extension", overrides=[f"mesh.cell={cell}"])

# %% [markdown]
# The load loop: Newton with a mixed-integration-point tow tangent at each step, steps
# adapted between ``loading.min_step`` and ``loading.max_step``, landing on the output
# levels 10, 15, 20 and 25 %. A step counts only if every quad stays convex.

# %%
out_dir = os.environ.get("PREFORM_DEMO_OUT") or tempfile.mkdtemp(prefix="bias-demo-")
outcome, run_dir = run_case(case, os.path.join(out_dir, "run"), MPI.COMM_WORLD)

# %% [markdown]
# Before jamming the centre follows the pin-jointed net; past the stage thresholds
# (26.8° and 18.5° half angle) the medium stiffens and the angle levels off while the
# force climbs.

# %%
if MPI.COMM_WORLD.rank == 0:
    print(f"status: {outcome.status} ({outcome.reason})")
    print(" elongation  force (lbf)  centre half angle (deg)  pin-jointed (deg)")
    for row in outcome.history:
        e = row["elongation"]
        theory = pin_jointed_half_angle(e, case.mesh.length, case.mesh.width)
        print(f"  {100 * e:6.2f} %  {row['force']:10.4g}  {row['center_half_angle']:12.2f}"
              f"  {theory:17.2f}")  # fmt: skip
    print(f"results and pictures in {run_dir}")
