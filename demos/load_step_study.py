# %% [markdown]
# # A load-step study: where the preform jams
#
# The transition medium's stage thresholds decide when the bias-extension specimen
# stops scissoring freely: below the initial jamming half angle the medium stiffens
# (stage 2), below the final one it locks up (stage 3). The thesis read them as 26.8°
# and 18.5° (log strains −0.45 and −0.80 from 45°), but a fabric's jamming angle
# depends on its tow width and spacing (McBride–Chen gives 29.6° for w0 = 0.21 in,
# s0 = 0.25 in). This demo sweeps the initial jamming half angle over a case and lays
# the members' force and centre fiber angle side by side, with the ideal pin-jointed
# net for reference.
#
# What it emphasises: a study is a base case plus swept dotted keys; every member is
# validated before anything runs, runs into its own directory, and a second run of the
# same study into the same directory only reads the finished members back. Units:
# inch, lbf, s, psi; angles in degrees.
#
# Run it with ``.venv/bin/python demos/load_step_study.py`` (the thesis mesh, cell
# 1/6 in) or, as the tests do, with ``PREFORM_DEMO_CELL=2/3`` for a coarse mesh. The
# same study from the command line: ``preform study STUDY.toml --out DIR`` with the
# TOML printed below.

# %%
import contextlib
import os
import tempfile

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
from mpi4py import MPI

import dolfinx_preform as dp

comm = MPI.COMM_WORLD
cell = os.environ.get("PREFORM_DEMO_CELL", "1/6")
study = dp.Study(
    "bias-extension",
    {"medium.stage2_half_angle": [30.0, 26.8, 24.0]},
    settings={"mesh.cell": cell, "loading.max_elongation": 0.2, "output.fields": False},
)
if comm.rank == 0:
    print(study.to_toml())

# %% [markdown]
# Each member is a full implicit run (Newton on the coupled tow–medium system, adaptive
# steps landing on 10, 15 and 20 %). A member that reaches the model's kinematic limit
# before 20 % stops there with ``status = "limit"``, its converged steps kept.

# %%
out = os.environ.get("PREFORM_DEMO_OUT") or tempfile.mkdtemp(prefix="study-demo-")
out = comm.bcast(os.path.join(out, "jamming_study"), root=0)
result = study.run(out, comm, progress=True)

# %% [markdown]
# The table holds every converged step of every member, the swept value in its own
# column: read it with any CSV tool. Until the centre reaches the largest threshold
# the three members coincide (on the thesis mesh they follow the pin-jointed net to
# within half a degree up to 10 %; the coarse test mesh lags it). The earlier the
# medium jams (the larger the threshold angle), the earlier the force climbs, while the
# centre angle hardly changes: at these loads the tows, not the medium, set the
# kinematics, and jamming shows in the force first. The dotted lines in ``study.png``
# are each member's thresholds.

# %%
table = result.table
if comm.rank == 0:
    print(" member  jamming half angle  status     final elongation  force (lbf)  centre (deg)")
    for m in result.members:
        rows = table["member"] == m["id"]
        print(
            f"  {m['id']}  {m['settings']['medium.stage2_half_angle']:14.1f}°    "
            f"{m['status']:9s}  {100 * m['final_elongation']:10.2f} %  "
            f"{table['force'][rows][-1]:11.4g}  {table['center_half_angle'][rows][-1]:11.2f}"
        )
    print(f"table {result.table_path}, picture {result.plot_path}")

# %% [markdown]
# Run again into the same directory: nothing is recomputed.

# %%
again = study.run(out, comm)
if comm.rank == 0:
    print(f"second pass: reused {again.reused}, ran {again.ran}")
    state = "completed" if again.completed else "stopped early"
    print(f"status: {len(again.members)} members {state}")
