# %% [markdown]
# # Calibrating the transition medium to a force–elongation curve
#
# The thesis tuned the medium's stage moduli by hand until the bias-extension force
# looked like the test's. Here the same question is a bounded least-squares problem:
# find the parameters p that minimise Σ (F(e_i; p) − F_i)² over the measured points
# (e_i, F_i), every F(e_i; p) an implicit run of the case whose load steps land on the
# e_i. ``scipy.optimize.least_squares`` does the search with bounds from the case
# schema (moduli > 0, Poisson ratios in (−1, 0.5)), and the report gives each
# parameter's sensitivity and standard error, so one sees which parameters the curve
# actually determines.
#
# No measured curve ships with the project (the thesis' Fig. 51 data are not
# available), so this demo makes one: the solver's own curve for a known stage-1
# modulus and Poisson ratio, with 1 % scatter added, and asks the fit to find them
# from a start well off. Units: inch, lbf, s, psi; elongation as a fraction of L.
#
# Run it with ``.venv/bin/python demos/calibration.py`` (the thesis mesh, cell 1/6 in:
# a few minutes) or, as the tests do, with ``PREFORM_DEMO_CELL=2/3``. From the command
# line: ``preform calibrate bias-extension --curve measured.csv --fit medium.E1 --fit
# medium.nu1 --out DIR``.

# %%
import contextlib
import os
import tempfile

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
import numpy as np
from mpi4py import MPI

import dolfinx_preform as dp

comm = MPI.COMM_WORLD
cell = os.environ.get("PREFORM_DEMO_CELL", "1/6")
out = os.environ.get("PREFORM_DEMO_OUT") or tempfile.mkdtemp(prefix="calibration-demo-")
out = comm.bcast(out, root=0)
true = {"medium.E1": 8.0, "medium.nu1": 0.15}
points = [0.02, 0.04, 0.06, 0.08, 0.10, 0.12]
common = {"mesh.cell": cell, "loading.initial_step": 0.02, "loading.max_step": 0.02}

# %% [markdown]
# The "measurement": the model with the true values, up to 12 % elongation (the medium
# stays in stage 1, before jamming), with 1 % multiplicative scatter.

# %%
truth = dp.run(
    dp.build_case(
        "bias-extension",
        {**common, **true, "loading.max_elongation": points[-1], "loading.output_levels": points,
         "output.fields": False, "output.plots": False},
    ),
    os.path.join(out, "truth"),
    comm,
)  # fmt: skip
h = truth.history
at = np.isin(np.round(h["elongation"], 12), np.round(points, 12))
scatter = 1.0 + 0.01 * np.random.default_rng(6).standard_normal(at.sum())
measured = (h["elongation"][at], h["force"][at] * scatter)

# %% [markdown]
# First the thesis' question: the stage-1 modulus alone, the Poisson ratio held at its
# value. Each evaluation is a full run; the finite-difference Jacobian costs one more
# run per parameter and iteration.

# %%
alone = dp.calibrate(
    measured,
    ["medium.E1"],
    os.path.join(out, "fit_E1"),
    settings={**common, "medium.nu1": true["medium.nu1"]},
    start={"medium.E1": 12.0},
    comm=comm,
    progress=True,
)

# %% [markdown]
# Then both, from E1 = 12 psi and ν1 = 0.25.

# %%
both = dp.calibrate(
    measured,
    list(true),
    os.path.join(out, "fit_E1_nu1"),
    settings=common,
    start={"medium.E1": 12.0, "medium.nu1": 0.25},
    comm=comm,
    progress=True,
)

# %% [markdown]
# With scatter in the data no fit returns the true values exactly; the standard errors
# (from the linearised covariance, with as few degrees of freedom as there are points
# beyond the parameters) say roughly how far off they may be. The force depends on E1
# strongly and on ν1 weakly (the sensitivities: the force change, as a fraction of the
# peak force, per unit relative change of the parameter), and the two are strongly
# correlated: a stiffer, less contracting medium pulls much like a softer one that
# contracts more. So E1 alone is well determined by the curve, E1 and ν1 together much
# less so: a bias-extension force curve before jamming fixes about one combination of
# the stage-1 constants, and a second kind of test (or the measured fiber angle) is
# needed to tell them apart. ``calibration.png`` in each fit directory shows the
# measured points, the fitted and start curves and the residuals.

# %%
if comm.rank == 0:
    for result in (alone, both):
        rep = result.report
        print(f"fit of {', '.join(result.parameters)}:")
        print(f"  status: {'converged' if result.success else 'not converged'} ({result.message})")
        print("  parameter   true     start    fitted   std. error  sensitivity")
        for k, p in rep["parameters"].items():
            se = p["standard_error"]
            print(
                f"  {k:10s} {true[k]:7.4g}  {p['start']:7.4g}  {p['fit']:7.4g}  "
                f"{se if se is None else f'{se:9.3g}'}  {p['sensitivity']:10.3g}"
            )
        if rep["correlation"] is not None and len(rep["correlation"]) > 1:
            print(f"  correlation of the two: {rep['correlation'][0][1]:.3f}")
        r = rep["residual"]
        print(
            f"  RMS residual {r['rms_lbf']:.3g} lbf, RMS relative error "
            f"{100 * r['rms_relative']:.2f} % (the scatter: 1 %), {rep['evaluations']} runs"
        )
        print(f"  report and picture in {result.directory}")
