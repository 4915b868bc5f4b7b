"""Trial: how far a static-implicit hemisphere drape gets (issue 4, not yet a case).

    .venv/bin/python benchmarks/drape_trial.py [--cell 1/3] [--to 1.0]
        [--compression-ratio 0] [--slack-strain 1e-5] [--speed 1.0] [--step 0.05] [--penalty 1e3]
        [--mass-scale 1] [--no-mip]

The thesis set-up on an 8 × 8 in ±45° checkerboard: a rigid sphere of radius 2 in rising
into the blank, the blank between two zero-gap holder plates (10 × 10 in, 6 × 6 in
opening, edge radius 0.1 in), frictionless; the rigid in-plane motions removed exactly
by the symmetries (centre node fixed in plane, u_x = u_y at a diagonal node through a
point spring). Newton on F_s + PᵀF_t + contact + backward-Euler lumped inertia (the
S-2 glass preform's mass, :func:`~dolfinx_preform.solver.explicit.lumped_mass`, times
``--mass-scale``, the punch moving at ``--speed`` in/s), with a pyramid predictor for the
first step (w = d (1 − s/3), s the plan distance to the opening's square) and a secant
predictor after. Steps grow after easy solves and are cut back on failure; the run stops
at ``--to`` or when the step falls below 1e-4 in.

Writes benchmarks/results/drape_trial.json (one record per invocation, merged by key):
penetration reached, steps, Newton iterations, punch force, largest penetration,
kinetic energy and backward-Euler dissipation, wall time. Units: in, lbf, lbf·in, s.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from fractions import Fraction
from pathlib import Path

with contextlib.suppress(ImportError):  # the PyPI wheel's MPI preload; absent on Debian
    import dolfinx_solver  # noqa: F401
import numpy as np
from mpi4py import MPI

from dolfinx_preform.geometry import CheckerboardSpec, checkerboard_model, gmsh_session
from dolfinx_preform.materials.tow import TowSection
from dolfinx_preform.materials.transition_medium import TransitionMedium
from dolfinx_preform.mesh import load_preform
from dolfinx_preform.post.measures import corner_jacobians
from dolfinx_preform.solver.explicit import lumped_mass
from dolfinx_preform.solver.newton import NewtonSolver
from dolfinx_preform.solver.nodal import (
    BackwardEulerInertia,
    NodalSpace,
    PenaltyContact,
    PointSpring,
)
from dolfinx_preform.solver.system import CoupledSystem, Dirichlet
from dolfinx_preform.tools import HolderPlate, Sphere

comm = MPI.COMM_WORLD
OUT = Path(__file__).resolve().parent / "results" / "drape_trial.json"


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def run(args) -> dict:
    cell = float(Fraction(args.cell))
    spec = CheckerboardSpec(8.0, 8.0, cell, 45.0)
    with contextlib.ExitStack() as st:
        if comm.rank == 0:
            st.enter_context(gmsh_session())
        checkerboard_model(spec, comm=comm)
        pm = load_preform(None, comm)
    system = CoupledSystem(
        pm,
        TransitionMedium,
        TowSection(),
        mip=not args.no_mip,
        tow_compression_ratio=args.compression_ratio,
        tow_slack_strain=args.slack_strain,
    )
    nodes = NodalSpace(system.Vs)
    c = (4.0, 4.0)
    punch = Sphere(2.0, (c[0], c[1], -2.0))
    plates = [HolderPlate(3.0, 5.0, s, 0.0, 0.1, c, name="holder") for s in (1, -1)]
    contact = PenaltyContact(nodes, [punch, *plates], args.penalty)
    inertia = BackwardEulerInertia(nodes, args.mass_scale * lumped_mass(system).function.x.array)
    X = nodes.X
    centre = np.flatnonzero(np.linalg.norm(X[:, :2] - c, axis=1) < 1e-9)
    on_diag = (c[0] + 2 * cell, c[1] + 2 * cell)
    diag = np.flatnonzero(np.linalg.norm(X[:, :2] - on_diag, axis=1) < 1e-9)
    spring = PointSpring(nodes, diag, (1.0, -1.0, 0.0), 1e4)
    system.nodal_terms = [contact, inertia, spring]
    dofs = np.concatenate([3 * centre, 3 * centre + 1]).astype(np.int32)
    system.set_dirichlet([Dirichlet(dofs, np.zeros(len(dofs)), np.zeros(len(dofs)))])
    newton = NewtonSolver(system, {"snes_max_it": 25, "snes_rtol": 1e-9, "snes_atol": 1e-8})
    x = system.create_vector()
    x_nm1, load_nm1 = None, 0.0
    load, step, its, fails = 0.0, 0, 0, 0
    dl = args.step
    kin = diss = 0.0
    force = pen = 0.0
    t0 = time.perf_counter()
    stop = "reached --to"
    while load < args.to - 1e-12:
        target = min(load + dl, args.to)
        inertia.start_step((target - load) / args.speed)
        contact.start_step(x.array_r, (target - load) / args.speed)
        x_start = x.copy()
        if step == 0:
            s = np.maximum(np.abs(X[:, 0] - c[0]), np.abs(X[:, 1] - c[1]))
            with x.localForm() as xl:
                xl.array[: 3 * len(X)].reshape(-1, 3)[:, 2] = target * np.maximum(0.0, 1 - s / 3)
        elif x_nm1 is not None and not args.no_predictor:
            x.axpy((target - load) / (load - load_nm1), x - x_nm1)
        system.apply_bc_values(x, target)
        system.tow.start_step()
        res = newton.solve(x)
        its += res.iterations
        if not res.converged:
            fails += 1
            x_start.copy(x)
            dl /= 2
            if dl < 1e-4:
                stop = f"step below 1e-4 in at {load:.4f} in: Newton {res.reason}"
                break
            continue
        system.store(x)
        x_nm1, load_nm1 = x_start, load
        force = -float(contact.tool_force(x.array_r, target, punch)[2])
        kin, d = inertia.finish_step(x.array_r)
        diss += d
        pen = contact.max_penetration(x.array_r, target)
        system.medium.commit()
        load, step = target, step + 1
        n_local = pm.membrane.topology.index_map(2).size_local
        cj = comm.allreduce(float(corner_jacobians(pm.membrane, system.u)[:n_local].min()), MPI.MIN)
        say(
            f"step {step:4d} d = {load:.4f} in  its {res.iterations:2d}  punch force "
            f"{force:.3e} lbf  penetration {pen:.1e} in  min J {cj:.3f}  "
            f"KE {kin:.2e} lbf·in  {time.perf_counter() - t0:.1f} s"
        )
        if res.iterations <= 6:
            dl = min(1.5 * dl, 4 * args.step)
    return {
        "cell": args.cell,
        "compression_ratio": args.compression_ratio,
        "slack_strain": args.slack_strain,
        "speed_in_per_s": args.speed,
        "mass_scale": args.mass_scale,
        "penalty_psi_per_in": args.penalty,
        "mip": not args.no_mip,
        "requested_in": args.to,
        "reached_in": load,
        "stop": stop,
        "steps": step,
        "failed_attempts": fails,
        "newton_iterations": its,
        "punch_force_lbf": force,
        "max_penetration_in": pen,
        "kinetic_energy_lbf_in": kin,
        "dissipated_lbf_in": diss,
        "wall_s": time.perf_counter() - t0,
        "ranks": comm.size,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cell", default="1/3")
    p.add_argument("--to", type=float, default=1.0)
    p.add_argument("--compression-ratio", type=float, default=0.0)
    p.add_argument("--slack-strain", type=float, default=1e-5)
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--step", type=float, default=0.05)
    p.add_argument("--penalty", type=float, default=1e3)
    p.add_argument("--mass-scale", type=float, default=1.0)
    p.add_argument("--no-mip", action="store_true")
    p.add_argument("--no-predictor", action="store_true", help="no secant predictor")
    args = p.parse_args()
    rec = run(args)
    say(json.dumps(rec, indent=1))
    if comm.rank == 0:
        data = json.loads(OUT.read_text()) if OUT.exists() else {}
        key = (
            f"cell={args.cell} r={args.compression_ratio:g} d={args.slack_strain:g} "
            f"v={args.speed:g} "
            f"m={args.mass_scale:g} k={args.penalty:g} mip={not args.no_mip} np={comm.size}"
        )
        data[key] = rec
        OUT.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main()
