"""Restart checkpoints of explicit runs (central differences, :mod:`..solver.explicit`).

An explicit run writes a checkpoint at every ``output.checkpoint_every``-th history row
(the rows are the explicit run's converged steps; the checkpoint directory is named by
the time-step count). What the next time step depends on, keyed by input node and cell
numbers (:func:`~dolfinx_preform.checkpoint.write_checkpoint`), so any number of ranks
can restart it:

* the integrator (:class:`~..solver.explicit.CentralDifference`), per membrane node:
  displacement (in), velocity (in/s), acceleration (in/s²), internal force (lbf) and the
  clamp reaction at the prescribed dofs (lbf); in ``meta.json`` the time (s), the step
  count, the selective mass's refresh interval and next refresh, the initial kinetic
  energy and the energy accumulators (work of the internal and external forces, damping;
  lbf·in; per rank, summed onto rank 0 when the partition changes);
* with the sliding tows (:mod:`..solver.explicit_sliding`, ``meta.json`` says
  ``sliding``): the same five arrays of the tows' own unknowns, per tow node
  (``explicit.x_t`` ...);
* with the selective mass (:class:`~..solver.explicit.SelectiveMass`): the displacement
  that sets its direction, per tow node, its largest lag and update count (the mass is
  re-assembled and refactorised from them);
* the transition medium's committed history, every array of its ``snapshot()``;
* the time loop's own state, in ``meta.json``: the next output row, the current and
  smallest time steps, the largest kinetic-energy ratio and energy-balance error so far,
  every history row and the energy trace (``energy.csv`` is rewritten from it); on rank 0
  the frames of the pictures.

The generic pieces (:func:`integrator_arrays`, :func:`restore_integrator`) take any
:class:`~..solver.explicit.CentralDifference` on a coupled system: another explicit case
adds its loop state to the meta data and calls them the way
:class:`ExplicitCheckpointer` and :func:`restore_explicit` do for the bias case (the
explicit drape: :mod:`.drape_explicit_restart`). Units:
in, lbf, s, psi, lbf·in.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..checkpoint import (
    CHECKPOINT_DIR,
    medium_arrays,
    node_keys,
    qp_keys,
    read_arrays,
    read_pickle,
    restore_medium,
    write_checkpoint,
)
from ..exceptions import InputError

__all__ = [
    "ExplicitCheckpointer",
    "ExplicitLoopState",
    "energy_rows",
    "integrator_arrays",
    "restore_explicit",
    "restore_integrator",
]

RUN_KIND = "explicit-bias-extension"
TRACE_KEYS = ("time", "elongation", "kinetic", "internal", "external", "damping")


@dataclass
class ExplicitLoopState:
    """What :meth:`.bias_extension_explicit.ExplicitBiasExtension.run` needs to go on."""

    step: int  # time steps taken
    k_out: int  # index of the next history row
    dt: float  # s, the current nominal step
    min_dt: float  # s
    max_ratio: float
    max_balance: float
    wall_time: float  # s in the time loop so far
    history: list[dict] = field(default_factory=list)
    trace: dict = field(default_factory=dict)
    frames: list[dict] = field(default_factory=list)


def _sliding(integ) -> bool:
    """Does the integrator run the sliding system (unknowns [membrane | tows])?"""
    return integ.n != integ.system.n_owned


def _keys(integ) -> dict[str, np.ndarray]:
    sys_ = integ.system
    keys = {"node": node_keys(sys_.Vs), "qp": qp_keys(sys_.medium)}
    # selective mass: its direction on the tow nodes; sliding tows: their own unknowns
    if hasattr(integ.op, "refresh") or _sliding(integ):
        keys["tow_node"] = node_keys(sys_.Vt)
    return keys


#: The integrator's arrays (explicit.x, .v, .a, .f, .r; the sliding tows' part with "_t").
_STATE = ("x", "v", "a", "f", "r")


def integrator_arrays(integ) -> tuple[dict, dict, dict]:
    """(keys, arrays, meta) of a :class:`~..solver.explicit.CentralDifference` and of its
    system's medium, for :func:`~dolfinx_preform.checkpoint.write_checkpoint`.
    Collective."""
    keys = _keys(integ)
    nodes = len(keys["node"])
    r = np.zeros(integ.n)
    r[integ.pdofs] = integ._r
    state = dict(zip(_STATE, (integ.x.array_r, integ.v, integ.a, integ.f, r), strict=True))
    ns = 3 * nodes
    arrays = {
        f"explicit.{k}": ("node", np.asarray(a[:ns], dtype=float).reshape(nodes, 3).copy())
        for k, a in state.items()
    }
    if _sliding(integ):  # the tows' own unknowns, per tow node
        n_t = len(keys["tow_node"])
        for k, a in state.items():
            part = np.asarray(a[ns:], dtype=float).reshape(n_t, 3).copy()
            arrays[f"explicit.{k}_t"] = ("tow_node", part)
    arrays.update({k: ("qp", v) for k, v in medium_arrays(integ.system.medium).items()})
    meta = {
        "t": integ.t,
        "steps": integ.steps,
        "interval": integ._interval,
        "next_refresh": integ._next_refresh,
        "kinetic0": integ._kinetic0,
        "local_sums": [list(map(float, s)) for s in integ.comm.allgather(integ._local)],
    }
    if _sliding(integ):
        meta["sliding"] = True
    if hasattr(integ.op, "refresh"):
        mass = integ.mass
        n_t = len(keys["tow_node"])
        arrays["explicit.u_dir"] = (
            "tow_node",
            mass.u_dir.x.array[: 3 * n_t].reshape(n_t, 3).copy(),
        )
        meta["selective"] = {"lag": mass.lag, "updates": mass.updates}
    return keys, arrays, {"integrator": meta}


def restore_integrator(integ, checkpoint: Path, meta: dict) -> bool:
    """Put the checkpoint's integrator and medium state into ``integ`` (instead of
    ``integ.start()``); returns whether the partition is the checkpoint's (then a
    caller's per-rank sums may be put back rank by rank). Collective."""
    keys = _keys(integ)
    if hasattr(integ.op, "refresh") != ("selective" in meta["integrator"]):
        raise InputError("explicit.mass", "differs from the checkpointed run's: must be the same")
    sliding = _sliding(integ)
    if sliding != bool(meta["integrator"].get("sliding", False)):
        raise InputError(
            "model.formulation", "differs from the checkpointed run's: must be the same"
        )
    arrays, same = read_arrays(checkpoint, meta, integ.comm, keys)
    same = same and integ.comm.size == int(meta["ranks"])
    m = meta["integrator"]

    def state(k: str) -> np.ndarray:
        a = arrays[f"explicit.{k}"].ravel()
        return np.concatenate([a, arrays[f"explicit.{k}_t"].ravel()]) if sliding else a

    integ.x.array[:] = state("x")
    integ.v = state("v").copy()
    integ.a = state("a").copy()
    integ._k = 0
    integ._F[0].array[:] = state("f")
    integ._r = state("r")[integ.pdofs].copy()
    integ.t, integ.steps = float(m["t"]), int(m["steps"])
    integ._interval, integ._next_refresh = int(m["interval"]), int(m["next_refresh"])
    integ._kinetic0 = float(m["kinetic0"])
    sums = np.asarray(m["local_sums"], dtype=float)
    if sums.shape[1] < len(integ._local):  # a checkpoint from before the refresh term
        sums = np.pad(sums, ((0, 0), (0, len(integ._local) - sums.shape[1])))
    if same:
        integ._local[:] = sums[integ.comm.rank]
    else:  # another partition: the totals on rank 0
        integ._local[:] = sums.sum(axis=0) if integ.comm.rank == 0 else 0.0
    restore_medium(integ.system.medium, arrays)
    if hasattr(integ.op, "refresh"):
        mass = integ.mass
        n_t = len(keys["tow_node"])
        mass.u_dir.x.array[: 3 * n_t] = arrays["explicit.u_dir"].ravel()
        mass.u_dir.x.scatter_forward()
        mass.lag = float(m["selective"]["lag"])
        mass.updates = int(m["selective"]["updates"])
        mass._assemble()
        integ.op._factorise()
        integ.mass_changed()
    integ.system.store(integ.x)
    return same


def energy_rows(trace: dict) -> list[dict]:
    """The ``energy.csv`` rows of an energy trace (as :meth:`ExplicitBiasExtension.run`
    writes them: kinetic_ratio = kinetic / internal, inf while internal <= 0)."""
    rows = []
    for i in range(len(trace.get("time", []))):
        k, w = trace["kinetic"][i], trace["internal"][i]
        rows.append(
            {
                "time": trace["time"][i],
                "elongation": trace["elongation"][i],
                "kinetic": k,
                "internal": w,
                "external_work": trace["external"][i],
                "damping": trace["damping"][i],
                "kinetic_ratio": k / w if w > 0 else math.inf,
            }
        )
    return rows


class ExplicitCheckpointer:
    """``checkpointer(sim, state)`` after each history row of the explicit bias run:
    a checkpoint every ``every`` rows. Collective."""

    def __init__(self, run_dir: str | os.PathLike, every: int, case_dict: dict, comm, frames):
        self.root = Path(run_dir) / CHECKPOINT_DIR
        self.every = int(every)
        self.case_dict = case_dict
        self.comm = comm
        self.frames = frames
        self.written: list[int] = []

    def __call__(self, sim, state: ExplicitLoopState) -> bool:
        if self.every <= 0 or state.k_out % self.every:
            return False
        keys, arrays, meta = integrator_arrays(sim.integrator)
        meta.update(
            {
                "run": RUN_KIND,
                "k_out": state.k_out,
                "dt": state.dt,
                "min_dt": state.min_dt,
                "max_ratio": state.max_ratio,
                "max_balance": state.max_balance,
                "wall_time": state.wall_time,
                "history": state.history,
                "case": self.case_dict,
            }
        )
        write_checkpoint(
            self.root,
            state.step,
            self.comm,
            keys=keys,
            arrays=arrays,
            meta=meta,
            rank0={"frames": self.frames, "trace": state.trace},
        )
        self.written.append(state.step)
        return True


def _real(v) -> float:
    """A float of meta.json, where a non-finite value was written as null (an energy
    ratio with no internal work: inf)."""
    return math.inf if v is None else float(v)


def restore_explicit(sim, checkpoint: Path, meta: dict) -> ExplicitLoopState:
    """Put the checkpoint into the explicit bias run ``sim``; the loop state for
    ``sim.run(resume=...)``. Collective."""
    if meta.get("run") != RUN_KIND:
        raise InputError(
            "--restart",
            f"{checkpoint} is a checkpoint of another kind of run: must be an explicit "
            "bias-extension run's",
        )
    restore_integrator(sim.integrator, checkpoint, meta)
    comm = sim.comm
    trace = read_pickle(checkpoint, "trace", comm, default=None)
    if trace is None or any(k not in trace for k in TRACE_KEYS):
        raise InputError("--restart", f"{checkpoint}: no energy trace: must be complete")
    return ExplicitLoopState(
        step=int(meta["step"]),
        k_out=int(meta["k_out"]),
        dt=float(meta["dt"]),
        min_dt=float(meta["min_dt"]),
        max_ratio=_real(meta["max_ratio"]),
        max_balance=_real(meta["max_balance"]),
        wall_time=float(meta["wall_time"]),
        history=[dict(r) for r in meta["history"]],
        trace={k: list(v) for k, v in trace.items()},
        frames=read_pickle(checkpoint, "frames", comm, default=[]) or [],
    )
