"""Benchmark: factorising the drape's reduced tangent Sᵀ J S with each LU PETSc offers.

    .venv/bin/python benchmarks/reduced_lu.py [--to 2.0] [--repeat 30]

Runs the README's faster thesis command (``demos/drape_clamped.toml``: the thesis mesh,
the symmetry eliminated, a quarter of the blank assembled) to ``--to`` in, takes the
reduced tangent Newton factorised last (1825 unknowns on the thesis mesh), and times a
numeric factorisation plus one solve with each direct solver this PETSc build has, the
symbolic analysis reused as Newton reuses it (the pattern does not change). Newton uses
MUMPS through PCREDUNDANT with ICNTL(7) = 7 (automatic ordering), ICNTL(8) = 0 (no
scaling, since session 20) and ICNTL(14) = 400
(:data:`dolfinx_preform.solver.newton.REDUCED_MUMPS`). Solvers this build lacks are
listed as such. Reports the median ms and the relative residual of the solve. Serial
only (the reduced LU is redundant: every rank factorises the whole matrix). Results in
``benchmarks/results/reduced_lu.json``. Units: ms.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
from mpi4py import MPI
from petsc4py import PETSc

from dolfinx_preform.cases.drape import Drape
from dolfinx_preform.config import load_case

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "reduced_lu.json"

#: (name, PETSc options without the prefix): MUMPS as Newton runs it and with other
#: orderings, PETSc's own LU with its orderings, SuperLU_dist, and the factorisation
#: packages a PETSc build may have (most PyPI builds do not).
VARIANTS = [
    (
        "mumps (Newton's since session 20: ICNTL(7) = 7, ICNTL(8) = 0, ICNTL(14) = 400)",
        {"mat_mumps_icntl_7": 7, "mat_mumps_icntl_8": 0, "mat_mumps_icntl_14": 400},
    ),
    (
        "mumps (Newton's before session 20: ICNTL(7) = 7, ICNTL(14) = 400, MUMPS' scaling)",
        {"mat_mumps_icntl_7": 7, "mat_mumps_icntl_14": 400},
    ),
    ("mumps ICNTL(7) = 7, MUMPS' own workspace (ICNTL(14) = 20)", {"mat_mumps_icntl_7": 7}),
    ("mumps AMD (ICNTL(7) = 0)", {"mat_mumps_icntl_7": 0}),
    ("mumps AMF (ICNTL(7) = 2)", {"mat_mumps_icntl_7": 2}),
    ("mumps QAMD (ICNTL(7) = 6)", {"mat_mumps_icntl_7": 6}),
    ("mumps METIS (ICNTL(7) = 5)", {"mat_mumps_icntl_7": 5}),
    ("mumps block low-rank (ICNTL(35) = 1)", {"mat_mumps_icntl_35": 1, "mat_mumps_cntl_7": 1e-12}),
    # session 20: the preprocessing and the pivoting (Newton's ordering, ICNTL(7) = 7)
    (
        "mumps no column permutation (ICNTL(6) = 0)",
        {"mat_mumps_icntl_7": 7, "mat_mumps_icntl_6": 0},
    ),
    (
        "mumps neither (ICNTL(6) = ICNTL(8) = 0)",
        {"mat_mumps_icntl_7": 7, "mat_mumps_icntl_6": 0, "mat_mumps_icntl_8": 0},
    ),
    ("mumps pivot threshold 0 (CNTL(1) = 0)", {"mat_mumps_icntl_7": 7, "mat_mumps_cntl_1": 0.0}),
    ("mumps pivot threshold 1e-3 (CNTL(1))", {"mat_mumps_icntl_7": 7, "mat_mumps_cntl_1": 1e-3}),
]
VARIANTS = [(n, {"pc_factor_mat_solver_type": "mumps", **o}) for n, o in VARIANTS]
VARIANTS += [
    (f"petsc {o}", {"pc_factor_mat_solver_type": "petsc", "pc_factor_mat_ordering_type": o})
    for o in ("nd", "rcm", "qmd", "1wd")
]
VARIANTS += [
    (s, {"pc_factor_mat_solver_type": s})
    for s in ("superlu_dist", "superlu", "umfpack", "klu", "strumpack", "mkl_pardiso")
]


def _cpu() -> str:
    """The CPU's model name (Linux), else the architecture."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def time_lu(A: PETSc.Mat, index: int, opts: dict, repeat: int) -> dict:
    prefix = f"reduced_lu_{index}_"
    o = PETSc.Options()
    for k, v in {"ksp_type": "preonly", "pc_type": "lu", **opts}.items():
        o[prefix + k] = v
    try:
        return _time(A, prefix, repeat)
    finally:
        for k in list(o.getAll()):
            if k.startswith(prefix):
                o.delValue(k)


def _time(A: PETSc.Mat, prefix: str, repeat: int) -> dict:
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    ksp.setFromOptions()
    b = A.createVecLeft()
    b.setRandom()
    x = b.duplicate()
    try:
        ksp.setUp()
        ksp.solve(b, x)
    except PETSc.Error as e:
        ksp.destroy()
        return {"available": False, "error": f"PETSc error {e.ierr}"}
    times = []
    for _ in range(repeat):
        A.assemble()  # a new matrix state: the numeric factorisation is redone
        t0 = time.perf_counter()
        ksp.setOperators(A)
        ksp.setUp()
        ksp.solve(b, x)
        times.append(time.perf_counter() - t0)
    r = b.duplicate()
    A.mult(x, r)
    r.axpy(-1.0, b)
    res = {
        "available": True,
        "ms": 1e3 * statistics.median(times),
        "relative_residual": r.norm() / b.norm(),
    }
    for obj in (ksp, b, x, r):
        obj.destroy()
    return res


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--to", type=float, default=2.0, help="penetration of the state (in)")
    p.add_argument("--repeat", type=int, default=30)
    args = p.parse_args()
    if MPI.COMM_WORLD.size != 1:
        raise SystemExit("reduced_lu.py: serial only (the reduced LU is redundant)")
    case = load_case(
        "drape",
        config="demos/drape_clamped.toml",
        overrides=[f"loading.max_penetration={args.to!r}"],
    )
    run = Drape(case, MPI.COMM_SELF)
    outcome = run.run()
    A = run.newton._Jr
    info = A.getInfo()
    rec = {
        "command": f"benchmarks/reduced_lu.py --to {args.to} --repeat {args.repeat}",
        "state": f"{outcome.status}: the faster thesis command's last tangent at "
        f"{outcome.history[-1]['penetration']:.4f} in",
        "unknowns": A.getSize()[0],
        "nonzeros": int(info["nz_used"]),
        "symmetric": bool(A.isSymmetric(1e-10)),
        "machine": f"{_cpu()}, Python {platform.python_version()}",
        "units": "ms (median of --repeat: numeric factorisation and one solve)",
        "solvers": {},
    }
    time_lu(A, len(VARIANTS), VARIANTS[0][1], args.repeat)  # the first timing ran slow
    for i, (name, opts) in enumerate(VARIANTS):
        res = time_lu(A, i, opts, args.repeat)
        rec["solvers"][name] = res
        if res["available"]:
            print(f"{name:48s} {res['ms']:7.2f} ms   residual {res['relative_residual']:.1e}")
        else:
            print(f"{name:48s} not in this PETSc build")
    OUT.write_text(json.dumps(rec, indent=1) + "\n")
    print(f"written to {OUT}")


if __name__ == "__main__":
    main()
