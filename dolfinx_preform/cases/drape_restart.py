"""Restart checkpoints of the implicit drape (:class:`.drape.Drape`).

What the next step of the drape depends on, and where it goes in a checkpoint
(:func:`~dolfinx_preform.checkpoint.write_checkpoint`, keyed by input node and cell
numbers, so any number of ranks can restart it):

* the converged displacement (in), per membrane node (``u_n``);
* the transition medium's converged history, every array of its ``snapshot()``, per
  quadrature point (``medium.*``);
* the backward-Euler inertia's state, every array of its ``snapshot()``: the previous
  displacement and velocity (in, in/s), per node (``inertia.*``);
* with ``tools.friction_law = "stick_slip"`` and friction, the tools' elastic slips
  (:attr:`~..solver.nodal.PenaltyContact.e_n`, in), per node and tool
  (``contact.elastic_slip``);
* in ``meta.json``: the step control (punch position, next increment, the hold after a
  failure of ``solver.step_ceiling``), the step, Newton iteration and attempt counters,
  the load-loop time, the running sums (punch work and dissipated energy, lbf·in; the
  last punch force, lbf, for the trapezoidal work) and every history row so far; on
  rank 0 the frames of the pictures (``frames.pkl``).

Nothing else carries over a step: the tows start each step from N(u) (MIP), the
contact's step motion is measured from the step's start position (taken from ``u_n``), the
symmetry spring and the Dirichlet data have no state, and the first-step predictor acts
at step 0 only (a checkpoint is never at step 0). Units: in, lbf, s, psi, lbf·in.
"""

from __future__ import annotations

import dataclasses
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

__all__ = ["DrapeCheckpointer", "DrapeLoopState", "restore_drape"]

RUN_KIND = "drape"


@dataclass
class DrapeLoopState:
    """What the drape's load loop needs to go on from a converged step."""

    step: int
    load: float  # punch travel of the last converged step (in)
    increment: float  # the step control's next increment (in)
    newton_iterations: int
    attempts: int
    wall_time: float  # s in the load loop so far
    punch_work: float  # lbf·in
    dissipated_energy: float  # lbf·in
    punch_force: float  # lbf, at the last converged step
    predictor_rest: int = 0  # accepted steps left without the velocity predictor
    step_cap: float | None = None  # in, the step control's hold after a failure (None: none)
    history: list[dict] = field(default_factory=list)
    frames: list[dict] = field(default_factory=list)
    vector: object = None  # set by restore_drape(): the converged vector


#: Checkpoint array of the tools' friction history (PenaltyContact.e_n), (nodes, 3 · tools).
CONTACT_SLIP = "contact.elastic_slip"


def _per_node(e: np.ndarray) -> np.ndarray:
    """(tools, nodes, 3) → (nodes, 3 · tools)."""
    return np.ascontiguousarray(e.transpose(1, 0, 2).reshape(e.shape[1], -1))


def _fields(state) -> dict[str, np.ndarray]:
    return {f.name: getattr(state, f.name) for f in dataclasses.fields(state)}


class DrapeCheckpointer:
    """``checkpointer(run, state, u_n)`` after each converged step of
    :meth:`.drape.Drape.run`: writes a checkpoint every ``every`` steps. Collective."""

    def __init__(self, run_dir: str | os.PathLike, every: int, case_dict: dict, comm, frames):
        self.root = Path(run_dir) / CHECKPOINT_DIR
        self.every = int(every)
        self.case_dict = case_dict
        self.comm = comm
        self.frames = frames  # the runner's list, appended as the run goes
        self.written: list[int] = []

    def __call__(self, run, state: DrapeLoopState, u_n) -> bool:
        if self.every <= 0 or state.step % self.every:
            return False
        sys_ = run.system
        keys = {"node": node_keys(sys_.Vs), "qp": qp_keys(sys_.medium)}
        arrays = {"u_n": ("node", u_n.array_r.reshape(-1, 3).copy())}
        arrays.update({k: ("qp", v) for k, v in medium_arrays(sys_.medium).items()})
        for name, a in _fields(run.inertia.snapshot()).items():
            arrays[f"inertia.{name}"] = ("node", np.asarray(a).reshape(len(keys["node"]), -1))
        if run.contact.has_history:  # the friction's elastic slips, per node and tool
            arrays[CONTACT_SLIP] = ("node", _per_node(run.contact.e_n))
        meta = {
            "run": RUN_KIND,
            "load": state.load,
            "increment": state.increment,
            "newton_iterations": state.newton_iterations,
            "attempts": state.attempts,
            "wall_time": state.wall_time,
            "punch_work": state.punch_work,
            "dissipated_energy": state.dissipated_energy,
            "punch_force": state.punch_force,
            "predictor_rest": state.predictor_rest,
            "step_cap": state.step_cap,
            "history": state.history,
            "case": self.case_dict,
        }
        write_checkpoint(
            self.root,
            state.step,
            self.comm,
            keys=keys,
            arrays=arrays,
            meta=meta,
            rank0={"frames": self.frames},
        )
        self.written.append(state.step)
        return True


def _optional_float(value) -> float | None:
    return None if value is None else float(value)


def restore_drape(run, checkpoint: Path, meta: dict) -> DrapeLoopState:
    """Put the checkpoint into the drape ``run`` (displacement, medium history, inertia
    state); return the loop state for ``run.run(resume=...)``. Collective."""
    if meta.get("run") != RUN_KIND:
        raise InputError(
            "--restart", f"{checkpoint} is a checkpoint of another kind of run: must be a drape's"
        )
    sys_ = run.system
    run.prime_linear_solver()  # the uninterrupted run's MUMPS analysis
    keys = {"node": node_keys(sys_.Vs), "qp": qp_keys(sys_.medium)}
    arrays, _same = read_arrays(checkpoint, meta, run.comm, keys)
    u_n = sys_.create_vector()
    u_n.array[:] = arrays["u_n"].ravel()
    restore_medium(sys_.medium, arrays)
    snap = run.inertia.snapshot()
    values = {}
    for name, a in _fields(snap).items():
        if f"inertia.{name}" not in arrays:
            raise InputError("--restart", f"{checkpoint}: no inertia state {name!r}")
        values[name] = arrays[f"inertia.{name}"].reshape(np.shape(a)).copy()
    run.inertia.restore(dataclasses.replace(snap, **values))
    if run.contact.has_history:
        if CONTACT_SLIP not in arrays:
            raise InputError(
                "tools.friction_law",
                f"{checkpoint} holds no elastic slips (written with the 'slip_rate' friction "
                "or before 'stick_slip' existed): must be 'slip_rate' to go on from it "
                "(--set tools.friction_law=slip_rate)",
            )
        e = run.contact.e_n
        run.contact.e_n = (
            arrays[CONTACT_SLIP].reshape(e.shape[1], e.shape[0], 3).transpose(1, 0, 2).copy()
        )
    sys_.store(u_n)
    return DrapeLoopState(
        step=int(meta["step"]),
        load=float(meta["load"]),
        increment=float(meta["increment"]),
        newton_iterations=int(meta["newton_iterations"]),
        attempts=int(meta["attempts"]),
        wall_time=float(meta["wall_time"]),
        punch_work=float(meta["punch_work"]),
        dissipated_energy=float(meta["dissipated_energy"]),
        punch_force=float(meta["punch_force"]),
        predictor_rest=int(meta.get("predictor_rest", 0)),  # older checkpoints: none
        step_cap=_optional_float(meta.get("step_cap")),  # older checkpoints: no hold
        history=[dict(r) for r in meta["history"]],
        frames=read_pickle(checkpoint, "frames", run.comm, default=[]) or [],
        vector=u_n,
    )
