"""Benchmark: the shell Jacobian's assembly, PETSc's element insertion against DOLFINx's CSR.

    .venv/bin/python benchmarks/jacobian_assembly.py [--cell 1/6] [--repeat 20]
    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/jacobian_assembly.py

On the README's thesis set-up (the thesis blank, D = 3.4e-6 lbf·in, symmetry eliminated)
in a perturbed state, the membrane-and-bending tangent (the system's ``Js_form``) is
assembled ``--repeat`` times each way:

* ``petsc``: ``dolfinx.fem.petsc.assemble_matrix`` into the PETSc matrix (one
  ``MatSetValuesLocal`` per cell and per interior facet: the code before
  :class:`~dolfinx_preform.solver.system.CsrAssembly`);
* ``csr``: :class:`~dolfinx_preform.solver.system.CsrAssembly` (DOLFINx's CSR, its
  reverse scatter, the owned rows into the PETSc matrix), split into the CSR assembly and
  the copy;
* the forms alone: the membrane's, the bending's, and an interior-facet form with a
  trivial kernel (what the insertion costs on its own), each both ways;
* the whole system Jacobian (``CoupledSystem.jacobian``: tows, PᵀJ_tP, contact) and the
  reduced one Newton factorises (Sᵀ J S);
* the system Jacobian with ``solver.lagged_tangent = "bending"``: at a solve's first
  iteration (the bending assembled too) and at its later ones (the bending's kept
  element sums reused).

Reports the median ms per call on each rank's slowest, and the largest difference
between the two matrices relative to their norm. Results merge into
``benchmarks/results/jacobian_assembly.json`` by rank count. Units: ms.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from fractions import Fraction
from pathlib import Path

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
import numpy as np
from mpi4py import MPI

from dolfinx_preform.cases.drape import Drape
from dolfinx_preform.config import load_case
from dolfinx_preform.solver.system import CsrAssembly

from petsc4py import PETSc  # isort: skip
import dolfinx.fem as fem  # isort: skip
import dolfinx.fem.petsc as fem_petsc  # isort: skip
import ufl  # isort: skip

OUT = Path(__file__).resolve().parent / "results" / "jacobian_assembly.json"
SETUP = [
    "medium.bending_stiffness=3.4e-6",
    "tools.friction=0.3",
    "tools.holder_pressure=0.05",
    "tows.compression_ratio=1",
    "solver.stall_iterations=4",
    "solver.impose_symmetry=true",
    "loading.max_penetration=0.05",
]


def timed(comm, fns: dict, repeat: int) -> dict:
    """Median over ``repeat`` rounds (after one warm-up) of the slowest rank's ms per call,
    the functions called in turn within each round (a shared machine's drift hits all
    alike)."""
    times = {k: [] for k in fns}
    for fn in fns.values():
        fn()
    for _ in range(repeat):
        for k, fn in fns.items():
            comm.barrier()
            t0 = time.perf_counter()
            fn()
            times[k].append(comm.allreduce(time.perf_counter() - t0, op=MPI.MAX))
    return {k: 1e3 * statistics.median(v) for k, v in times.items()}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cell", default="1/6")
    p.add_argument("--repeat", type=int, default=20)
    args = p.parse_args()
    comm = MPI.COMM_WORLD
    cell = float(Fraction(args.cell))
    run = Drape(load_case("drape", overrides=[*SETUP, f"mesh.cell={cell!r}"]), comm)
    s = run.system
    x = s.create_vector()
    rng = np.random.default_rng(comm.rank)
    with x.localForm() as xl:  # a state off the flat blank: every kernel branch works
        xl.array[:] = 1e-3 * rng.standard_normal(xl.array.size)
    x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
    s._set_state(x)
    s.tow.update_tangent_force()
    J = s.J
    v, du = ufl.TestFunction(s.Vs), ufl.TrialFunction(s.Vs)
    jit = {"cffi_extra_compile_args": ["-O3", "-march=native"]}
    forms = {
        "shell (membrane + bending)": s.Js_form,
        "membrane": fem.form(ufl.derivative(s.medium.residual(s.u, v), s.u, du), jit_options=jit),
        "bending": fem.form(ufl.derivative(run.bending.residual(s.u, v), s.u, du), jit_options=jit),
        "trivial interior-facet kernel": fem.form(
            ufl.inner(ufl.avg(du), ufl.avg(v)) * ufl.dS(metadata={"quadrature_degree": 2})
        ),
    }
    rows = {}
    for name, form in forms.items():
        Jf = fem_petsc.create_matrix(form)

        def petsc(form=form, Jf=Jf):
            Jf.zeroEntries()
            fem_petsc.assemble_matrix(Jf, form)
            Jf.assemble()

        csr = CsrAssembly(form, Jf)

        def via_csr(csr=csr, Jf=Jf):
            Jf.zeroEntries()
            csr.insert(Jf)
            Jf.assemble()

        def csr_only(csr=csr):
            csr.A.data[:] = 0.0
            fem.assemble_matrix(csr.A, csr.form)
            csr.A.scatter_reverse()

        petsc()
        ref = Jf.copy()
        via_csr()
        ref.axpy(-1.0, Jf)
        scale = Jf.norm(PETSc.NormType.INFINITY)
        rows[name] = {
            **timed(
                comm,
                {"petsc_ms": petsc, "csr_ms": via_csr, "csr_assembly_only_ms": csr_only},
                args.repeat,
            ),
            "max_difference_relative": ref.norm(PETSc.NormType.INFINITY) / scale if scale else 0.0,
        }
        ref.destroy()
        Jf.destroy()
    rows["system jacobian (CsrAssembly)"] = timed(
        comm, {"ms": lambda: s.jacobian(None, x, J, J)}, args.repeat
    )
    lag = Drape(
        load_case(
            "drape", overrides=[*SETUP, f"mesh.cell={cell!r}", "solver.lagged_tangent=bending"]
        ),
        comm,
    ).system

    def lag_first():
        lag.begin_solve()
        lag.jacobian(None, x, lag.J, lag.J)

    rows["system jacobian, lagged bending"] = timed(
        comm,
        {
            "first_iteration_ms": lag_first,
            "later_iterations_ms": lambda: lag.jacobian(None, x, lag.J, lag.J),
        },
        args.repeat,
    )
    nw = run.newton
    if nw.reduction is not None:
        nw._start_reduced(x)
        nw.reduction.restrict(x, nw._xr)
        rows["reduced jacobian S^T J S (CsrAssembly)"] = timed(
            comm, {"ms": lambda: nw._reduced_jacobian(None, nw._xr, nw._Jr, nw._Jr)}, args.repeat
        )
    record = {
        "cell_in": cell,
        "shells": s.preform.membrane.topology.index_map(2).size_global,
        "ranks": comm.size,
        "repeat": args.repeat,
        "machine": f"{platform.node()} ({platform.processor() or platform.machine()}), "
        f"load average {open('/proc/loadavg').read().split()[0]} at the end",
        "units": "ms per call (median of the slowest rank)",
        "forms": rows,
    }
    if comm.rank == 0:
        for name, r in rows.items():
            print(f"{name:42s} " + "  ".join(f"{k} {v:.3g}" for k, v in r.items()))
        data = json.loads(OUT.read_text()) if OUT.exists() else {}
        data[f"np={comm.size}"] = record
        OUT.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main()
