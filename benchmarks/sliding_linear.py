"""Benchmark: the sliding-tow system's Jacobian assembly and linear solvers (issue 7).

Runs the bias case with ``model.formulation = "sliding"`` at cell h/r (h = 1/6 in) to
``--to``, then on the Newton system of one further load increment (0.25 % elongation)
from that converged state measures, under whatever MPI launcher it is started with::

    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/sliding_linear.py --refine 2 --to 0.12

* ``jacobian``: the Jacobian callback (assembly straight into the AIJ matrix,
  :class:`dolfinx_preform.solver.sliding.SlidingSystem`) against the former assembly
  (block matrices, Pᵀ K_ww P, Pᵀ K_wt and K_tw P by PETSc products, MatNest → AIJ
  conversion), rebuilt here; both the best of 5, and the largest entry difference;
* ``direct``: MUMPS variants behind PCREDISTRIBUTE (the default's LU with the automatic
  ordering, METIS, SCOTCH, PORD, PT-SCOTCH, AMD; LDLᵀ; block low-rank LU): the first
  set-up (analysis + factorisation) and the best of 3 numerical refactorisations, the
  solve, the linear residual and the distance to the default's solution;
* ``iterative``: Krylov solvers to a relative tolerance of 1e-10 in at most 2000
  iterations (CG + block-Jacobi ICC(1), the ``iterative`` preset, at most 5000; CG and
  GMRES with GAMG, the translations as near-nullspace; GMRES + ASM/ILU(1); FGMRES with
  a multiplicative field split, MUMPS on the tows and GAMG on the membrane): time,
  iterations, converged reason.

Records go into ``benchmarks/results/sliding_linear.json`` under
``"h<r>/np<ranks>/to<to>"``. Units: s; elongation as a fraction.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "sliding_linear.json"
THESIS_CELL = 1 / 6  # in
R = "redistribute_"
DIRECT = {
    "mumps_lu_auto (default)": {},
    "mumps_lu_metis": {R + "mat_mumps_icntl_7": 5},
    "mumps_lu_scotch": {R + "mat_mumps_icntl_7": 3},
    "mumps_lu_pord": {R + "mat_mumps_icntl_7": 4},
    "mumps_lu_amd": {R + "mat_mumps_icntl_7": 0},
    "mumps_lu_ptscotch": {R + "mat_mumps_icntl_28": 2, R + "mat_mumps_icntl_29": 1},
    "mumps_ldlt": {R + "pc_type": "cholesky"},
    "mumps_lu_blr_1e-10": {R + "mat_mumps_icntl_35": 2, R + "mat_mumps_cntl_7": 1e-10},
}
_IT = {"ksp_rtol": 1e-10, "ksp_atol": 1e-14, "ksp_max_it": 2000}
ITERATIVE = {
    "cg_gamg": {**_IT, "ksp_type": "cg", "pc_type": "gamg", "pc_gamg_threshold": 0.01},
    "gmres_gamg_sor": {
        **_IT,
        "ksp_type": "gmres",
        "ksp_gmres_restart": 200,
        "pc_type": "gamg",
        "mg_levels_ksp_type": "richardson",
        "mg_levels_pc_type": "sor",
    },
    "gmres_asm2_ilu1": {
        **_IT,
        "ksp_type": "gmres",
        "ksp_gmres_restart": 200,
        "pc_type": "asm",
        "pc_asm_overlap": 2,
        "sub_pc_type": "ilu",
        "sub_pc_factor_levels": 1,
    },
    "fgmres_fieldsplit_mumps_gamg": {
        **_IT,
        "ksp_type": "fgmres",
        "pc_type": "fieldsplit",
        "pc_fieldsplit_type": "multiplicative",
        "fieldsplit_t_ksp_type": "preonly",
        "fieldsplit_t_pc_type": "lu",
        "fieldsplit_t_pc_factor_mat_solver_type": "mumps",
        "fieldsplit_s_ksp_type": "preonly",
        "fieldsplit_s_pc_type": "gamg",
    },
}


def _merge(path: Path, key: str, rec: dict):
    data = json.loads(path.read_text()) if path.exists() else {}
    data[key] = rec
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--refine", type=int, default=2, choices=[1, 2, 4], help="cell = h/r")
    ap.add_argument("--to", type=float, default=0.12, help="elongation of the state")
    ap.add_argument("--parts", default="jacobian,direct,iterative")
    ap.add_argument(
        "--iterative", default="all", help="comma-separated names of ITERATIVE to try (or all)"
    )
    ap.add_argument("--results", default=str(RESULTS))
    ap.add_argument("--note", default="")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    parts = set(args.parts.split(","))

    with contextlib.suppress(ImportError):  # the PyPI wheel's MPI preload
        import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)
    import dolfinx.fem.petsc as fem_petsc
    from mpi4py import MPI
    from petsc4py import PETSc

    from dolfinx_preform.cases.bias_extension import BiasExtension
    from dolfinx_preform.config import TowConfig, load_case
    from dolfinx_preform.solver.newton import DEFAULT_OPTIONS, LINEAR_SOLVERS

    comm = MPI.COMM_WORLD
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    case = load_case(
        "bias-extension",
        overrides=[
            f"mesh.cell={THESIS_CELL / args.refine!r}",
            # the tows narrowed with the cell (0.21 in ones overlap from h/2 on, which the
            # case rejects since session 21; the records before it kept 0.21 in)
            f"tows.width={TowConfig().width / args.refine!r}",
            "model.formulation=sliding",
            f"loading.max_elongation={args.to!r}",
            "output.fields=false",
            "output.plots=false",
        ],
    )
    run = BiasExtension(case, comm)
    out = run.run()
    s = run.system
    rec = {"refine": args.refine, "ranks": comm.size, "to": args.to, "note": args.note}
    rec["unknowns"] = s.F.getSize()
    rec["state"] = f"{out.status} at {out.final_elongation:g}"
    say(f"state: {rec['state']} ({out.newton_iterations} Newton its), {rec['unknowns']} unknowns")
    x = s.create_vector()
    x.array[: s.ns] = s.u.x.array[: s.ns]
    x.array[s.ns :] = s.u_t.x.array[: s.nt]
    s.apply_bc_values(x, out.final_elongation + 0.0025)
    F = s.create_vector()
    s.residual(None, x, F)
    J = s.J

    def best(f, n):
        ts = []
        for _ in range(n):
            comm.Barrier()
            t = time.perf_counter()
            f()
            comm.Barrier()
            ts.append(time.perf_counter() - t)
        return min(ts)

    if "jacobian" in parts:
        mats = {}

        def former():
            blocks = {}
            for key, form in (
                ("ss", s.Js_form),
                ("tt", s.Ktt_form),
                ("tw", s.Ktw_form),
                ("wt", s.Kwt_form),
                ("ww", s.Kww_form),
            ):
                if key not in mats:
                    mats[key] = fem_petsc.create_matrix(form)
                A = mats[key]
                A.zeroEntries()
                fem_petsc.assemble_matrix(A, form)
                A.assemble()
                blocks[key] = A
            P = s.P
            if "nest" not in mats:
                mats["ptkp"] = blocks["ww"].ptap(P)
                mats["ptkwt"] = P.transposeMatMult(blocks["wt"])
                mats["ktwp"] = blocks["tw"].matMult(P)
            else:
                blocks["ww"].ptap(P, result=mats["ptkp"])
                P.transposeMatMult(blocks["wt"], result=mats["ptkwt"])
                blocks["tw"].matMult(P, result=mats["ktwp"])
            blocks["ss"].axpy(
                1.0, mats["ptkp"], structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN
            )
            if "nest" not in mats:
                mats["nest"] = PETSc.Mat().createNest(
                    [[blocks["ss"], mats["ptkwt"]], [mats["ktwp"], blocks["tt"]]],
                    isrows=[s.is_s, s.is_t],
                    iscols=[s.is_s, s.is_t],
                    comm=comm,
                )
                mats["aij"] = mats["nest"].convert("aij", out=PETSc.Mat())
            else:
                mats["nest"].assemble()
                mats["nest"].convert("aij", out=mats["aij"])
            mats["aij"].zeroRowsColumns(s._bc_rows_global, diag=1.0)

        t_new = best(lambda: s.jacobian(None, x, J, J), 5)
        t_old = best(former, 5)
        diff = mats["aij"].copy()
        diff.axpy(-1.0, J, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        rec["jacobian"] = {
            "monolithic_s": t_new,
            "former_nest_products_s": t_old,
            "max_entry_difference_relative": diff.norm(PETSc.NormType.INFINITY)
            / J.norm(PETSc.NormType.INFINITY),
        }
        say("jacobian:", json.dumps(rec["jacobian"]))
        for m in mats.values():
            m.destroy()
        diff.destroy()

    opts = PETSc.Options()
    base = {k: v for k, v in DEFAULT_OPTIONS.items() if k.startswith(("ksp_", "pc_", R))}
    ref = None

    def trial(name, options, refactor):
        nonlocal ref
        pre = f"sl_{abs(hash(name))}_"
        options = {k: v for k, v in options.items() if v is not None}
        for k, v in options.items():
            opts[pre + k] = v
        ksp = PETSc.KSP().create(comm)
        ksp.setOptionsPrefix(pre)
        ksp.setOperators(J)
        if options.get("pc_type") == "fieldsplit":
            ksp.getPC().setType("fieldsplit")
            ksp.getPC().setFieldSplitIS(("s", s.is_s), ("t", s.is_t))
        ksp.setFromOptions()
        y = F.duplicate()
        y.set(0.0)
        r = {}
        try:
            r["setup_s"] = best(ksp.setUp, 1)
            if refactor:  # a new matrix state with the same pattern: numerical factorisation
                ts = []
                for _ in range(3):
                    s.jacobian(None, x, J, J)
                    ksp.setOperators(J)
                    ts.append(best(ksp.setUp, 1))
                r["numeric_factorisation_s"] = min(ts)
            r["solve_s"] = best(lambda: ksp.solve(F, y), 1)
            r["iterations"] = ksp.getIterationNumber()
            r["reason"] = int(ksp.getConvergedReason())
            res = F.duplicate()
            J.mult(y, res)
            res.axpy(-1.0, F)
            r["linear_residual_relative"] = res.norm() / F.norm()
            if ref is None:
                ref = y.copy()
            else:
                d = y.copy()
                d.axpy(-1.0, ref)
                r["distance_to_default_relative"] = d.norm() / ref.norm()
        except PETSc.Error as e:
            r["error"] = f"PETSc error {e.ierr}"
        ksp.destroy()
        for k in options:
            opts.delValue(pre + k)
        say(f"{name:30s}", json.dumps(r))
        return r

    if "direct" in parts:
        rec["direct"] = {n: trial(n, {**base, **o}, True) for n, o in DIRECT.items()}
    if "iterative" in parts:
        vs = []  # near-nullspace: the three translations, membrane and tows together
        for c in range(3):
            v = s.create_vector()
            v.array[:] = 0.0
            v.array[c : s.ns : 3] = 1.0
            v.array[s.ns + c :: 3] = 1.0
            v.normalize()
            vs.append(v)
        J.setNearNullSpace(PETSc.NullSpace().create(vectors=vs, comm=comm))
        if ref is None:
            trial("mumps_lu_auto (default)", base, False)
        preset = {k: v for k, v in LINEAR_SOLVERS["iterative"].items() if not k.startswith(R)}
        rec["iterative"] = {"cg_bjacobi_icc1 (preset)": trial("cg_bjacobi_icc1", preset, False)}
        chosen = ITERATIVE if args.iterative == "all" else args.iterative.split(",")
        rec["iterative"].update(
            {n: trial(n, ITERATIVE[n], False) for n in chosen if n in ITERATIVE}
        )
    if comm.rank == 0 and not args.no_save:
        key = f"h{args.refine}/np{comm.size}/to{args.to:g}"
        _merge(Path(args.results), key, rec)
    return 0


if __name__ == "__main__":
    sys.exit(main())
