"""Restart checkpoints of the explicit drape (:class:`.drape_explicit.ExplicitDrape`).

The explicit drape writes a checkpoint at every ``output.checkpoint_every``-th history
row (the directory is named by the time-step count), with what the next time step
depends on, keyed by input node and cell numbers
(:func:`~dolfinx_preform.checkpoint.write_checkpoint`), so any number of ranks can
restart it:

* the integrator and the medium's committed history: the generic pieces of
  :mod:`.explicit_restart` (:func:`~.explicit_restart.integrator_arrays`,
  :func:`~.explicit_restart.restore_integrator`): displacement (in), velocity (in/s),
  acceleration (in/s²), internal force (lbf) per membrane node, time (s), step count,
  energy accumulators (lbf·in), the selective mass's direction if any;
* the time loop's own state, in ``meta.json``: the next history row, the current and
  smallest time steps (s), the largest kinetic-energy ratios and energy-balance error
  so far, this rank's share of the punch work (lbf·in; per rank, summed onto rank 0 when
  the partition changes) and every history row; on rank 0 (``*.pkl``) the rows of
  ``energy.csv`` so far and the frames of the pictures.

* with friction (the stick-slip return mapping): the tools' committed elastic slips
  (:attr:`~..solver.nodal.PenaltyContact.e_n`, in, per node and tool,
  ``contact.elastic_slip``, as the implicit drape's checkpoint) and the positions they
  were committed at (``contact.reference``, in), from which the next trial slip is
  measured (a row need not fall on a commit).

Nothing else carries over a time step: the punch position is v t (set from the restored
time), the punch force of the work's trapezoid is recomputed from the restored state
(the same numbers), the contact's force cache is keyed by the state, the symmetry
constraint and the mass are rebuilt from the mesh (the selective mass from its
checkpointed direction).
Units: in, lbf, s, psi, lbf·in.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..checkpoint import CHECKPOINT_DIR, read_arrays, read_pickle, write_checkpoint
from ..exceptions import InputError
from .drape_restart import CONTACT_SLIP, _per_node
from .explicit_restart import _keys, integrator_arrays, restore_integrator

__all__ = [
    "RUN_KIND",
    "ExplicitDrapeCheckpointer",
    "ExplicitDrapeLoopState",
    "restore_explicit_drape",
]

RUN_KIND = "explicit-drape"

#: Checkpoint array of the positions (in) the friction's elastic slips were committed at.
CONTACT_REFERENCE = "contact.reference"

#: history columns that are inf, not nan, when written as json null (K / U with U <= 0)
_INF_COLUMNS = ("kinetic_ratio",)


@dataclass
class ExplicitDrapeLoopState:
    """What :meth:`.drape_explicit.ExplicitDrape.run` needs to go on after a row."""

    step: int  # time steps taken
    k_out: int  # index of the next history row
    dt: float  # s, the current nominal step
    min_dt: float  # s
    max_ratio: float  # largest K / U so far (after RATIO_START of the travel)
    max_share: float  # largest K / W, same window
    max_balance: float  # largest energy-balance error, same window
    work: float  # this rank's share of the punch work (lbf·in)
    wall_time: float  # s in the time loop so far
    history: list[dict] = field(default_factory=list)
    energy: list[dict] = field(default_factory=list)  # energy.csv rows so far
    frames: list[dict] = field(default_factory=list)


class ExplicitDrapeCheckpointer:
    """``checkpointer(xrun, state)`` after each history row of the explicit drape: a
    checkpoint every ``every`` rows. ``frames`` and ``energy`` are the runner's lists
    (pictures, energy.csv rows), appended as the run goes. Collective."""

    def __init__(
        self, run_dir: str | os.PathLike, every: int, case_dict: dict, comm, frames, energy
    ):
        self.root = Path(run_dir) / CHECKPOINT_DIR
        self.every = int(every)
        self.case_dict = case_dict
        self.comm = comm
        self.frames = frames
        self.energy = energy
        self.written: list[int] = []

    def __call__(self, xrun, state: ExplicitDrapeLoopState) -> bool:
        if self.every <= 0 or state.k_out % self.every:
            return False
        keys, arrays, meta = integrator_arrays(xrun.integrator)
        contact = xrun.drape.contact
        if contact.has_history:  # the friction's elastic slips and their reference
            arrays[CONTACT_SLIP] = ("node", _per_node(contact.e_n))
            arrays[CONTACT_REFERENCE] = ("node", contact.x_n.copy())
        meta.update(
            {
                "run": RUN_KIND,
                "k_out": state.k_out,
                "dt": state.dt,
                "min_dt": state.min_dt,
                "max_ratio": state.max_ratio,
                "max_share": state.max_share,
                "max_balance": state.max_balance,
                "work_local": [float(w) for w in self.comm.allgather(state.work)],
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
            rank0={"frames": self.frames, "energy": self.energy},
        )
        self.written.append(state.step)
        return True


def _real(v) -> float:
    """A float of meta.json, where a non-finite value was written as null (a ratio with
    nothing to divide by: inf)."""
    return math.inf if v is None else float(v)


def restore_explicit_drape(xrun, checkpoint: Path, meta: dict) -> ExplicitDrapeLoopState:
    """Put the checkpoint into the explicit drape ``xrun`` (integrator, medium history,
    punch position); return the loop state for ``xrun.run(resume=...)``. Collective."""
    if meta.get("run") != RUN_KIND:
        raise InputError(
            "--restart",
            f"{checkpoint} is a checkpoint of another kind of run: must be an explicit drape's",
        )
    integ = xrun.integrator
    comm = xrun.comm
    same = restore_integrator(integ, checkpoint, meta)
    contact = xrun.drape.contact
    if contact.has_history:
        arrays, _same = read_arrays(checkpoint, meta, comm, _keys(integ))
        if CONTACT_SLIP not in arrays or CONTACT_REFERENCE not in arrays:
            raise InputError(
                "tools.friction",
                f"{checkpoint} holds no elastic slips (a frictionless run's): must be the "
                "checkpointed run's",
            )
        e = contact.e_n
        contact.e_n = (
            arrays[CONTACT_SLIP].reshape(e.shape[1], e.shape[0], 3).transpose(1, 0, 2).copy()
        )
        contact.x_n = arrays[CONTACT_REFERENCE].reshape(-1, 3).copy()
        contact._cache = None
    xrun.system._load = integ.speed * integ.t  # the punch at d = v t, as at the row
    work = np.asarray(meta["work_local"], dtype=float)
    if same:
        local = float(work[comm.rank])
    else:  # another partition: the total on rank 0
        local = float(work.sum()) if comm.rank == 0 else 0.0
    energy = read_pickle(checkpoint, "energy", comm, default=None)
    if energy is None:
        raise InputError("--restart", f"{checkpoint}: no energy rows: must be complete")
    history = [dict(r) for r in meta["history"]]
    for r in history:
        for k in _INF_COLUMNS:
            if k in r and r[k] is None:
                r[k] = math.inf
    return ExplicitDrapeLoopState(
        step=int(meta["step"]),
        k_out=int(meta["k_out"]),
        dt=float(meta["dt"]),
        min_dt=float(meta["min_dt"]),
        max_ratio=_real(meta["max_ratio"]),
        max_share=_real(meta["max_share"]),
        max_balance=_real(meta["max_balance"]),
        work=local,
        wall_time=float(meta["wall_time"]),
        history=history,
        energy=[dict(r) for r in energy],
        frames=read_pickle(checkpoint, "frames", comm, default=[]) or [],
    )
