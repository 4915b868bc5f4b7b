"""Restart checkpoints of the implicit load loop: our own files, partition independent.

Every ``output.checkpoint_every`` converged steps the load loop writes
``DIR/checkpoints/step-NNNNNN/``:

``rank-RRRRR.npz``  one file per rank: the rank's owned values, each keyed by a global,
                    partition-independent index: the last two converged unknown vectors
                    (membrane displacement per input node of the mesh; with sliding tows
                    the tow displacement per tow node too; in) and the transition
                    medium's converged history at the quadrature points (strain, stress
                    in psi, stage) per input cell of the membrane and point;
``frames.pkl``      rank 0: the deformed-shape frames gathered so far (for the picture);
``meta.json``       written last, atomically: the step-control state (load, increment,
                    previous load), counters, load-loop time, every history row written
                    so far, the number of ranks and the resolved case.

A checkpoint counts only once its ``meta.json`` exists (every rank file is fsync'ed and
renamed into place before it), so a run killed while writing one falls back to the
previous checkpoint; older complete checkpoints are then removed. Restarting
(:func:`find_checkpoint`, :func:`check_same_case`, :func:`restore`) puts the values back by
their keys: a rank reads its own file when the partition is unchanged (same ranks, same
owned keys) and otherwise every rank file of the checkpoint, so any number of ranks can
restart any checkpoint (at the price of reading all of it on every rank). The tows carry
no state across steps (the MIP force starts from N(u) each step), so nothing else is
needed to continue bit for bit. Units: inch, psi, s.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import InputError
from .results import _fsync_dir, _on_rank0, write_json_atomic

__all__ = [
    "CHECKPOINT_DIR",
    "FORMAT",
    "Checkpointer",
    "LoopState",
    "check_same_case",
    "find_checkpoint",
    "read_meta",
    "restore",
]

CHECKPOINT_DIR = "checkpoints"
META = "meta.json"
FORMAT = "dolfinx_preform-checkpoint-1"


@dataclass
class LoopState:
    """What the load loop needs to go on from a converged step (see BiasExtension.run)."""

    step: int
    load: float  # last converged load (elongation, fraction of L)
    increment: float  # the step control's next increment
    load_nm1: float  # the load before it (secant predictor)
    newton_iterations: int
    attempts: int
    wall_time: float  # s in the load loop so far
    last_min_jacobian: float
    history: list[dict] = field(default_factory=list)
    frames: list[dict] = field(default_factory=list)
    # set by restore(): the last two converged unknown vectors are already in place
    vectors: tuple | None = None


# --- keys -------------------------------------------------------------------------------


def _node_keys(V) -> np.ndarray:
    from .coupling import owned_node_input_indices

    return owned_node_input_indices(V)


def _qp_layout(medium) -> tuple[np.ndarray, np.ndarray]:
    """(keys, local dofs) of this rank's owned quadrature points: key = cell·nq + q."""
    mesh = medium.mesh
    n_cells = mesh.topology.index_map(mesh.topology.dim).size_local
    dofs = medium.Q.dofmap.list[:n_cells]  # (cells, nq)
    nq = dofs.shape[1]
    orig = np.asarray(mesh.topology.original_cell_index[:n_cells], dtype=np.int64)
    keys = (orig[:, None] * nq + np.arange(nq)[None, :]).ravel()
    return keys, dofs.ravel()


def _sliding(system) -> bool:
    return hasattr(system, "is_t")


def _vector_parts(system, x) -> tuple[np.ndarray, np.ndarray | None]:
    """Owned membrane (n, 3) and tow (m, 3) blocks of the unknown vector ``x``."""
    a = x.array_r
    if _sliding(system):
        return a[: system.ns].reshape(-1, 3).copy(), a[system.ns :].reshape(-1, 3).copy()
    return a.reshape(-1, 3).copy(), None


def _set_vector(system, x, us: np.ndarray, ut: np.ndarray | None) -> None:
    if _sliding(system):
        x.array[: system.ns] = us.ravel()
        x.array[system.ns :] = ut.ravel()
    else:
        x.array[:] = us.ravel()


# --- writing ----------------------------------------------------------------------------


def _save_npz_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class Checkpointer:
    """Writes a checkpoint every ``every`` converged steps into ``run_dir/checkpoints``.

    Call it as ``checkpointer(run, state, u_n, u_nm1)`` after each converged step (the
    load loop does, see ``BiasExtension.run(checkpoint=...)``); collective.
    """

    def __init__(self, run_dir: str | os.PathLike, every: int, case_dict: dict, comm):
        self.root = Path(run_dir) / CHECKPOINT_DIR
        self.every = int(every)
        self.case_dict = case_dict
        self.comm = comm
        self.written: list[int] = []

    def due(self, step: int) -> bool:
        return self.every > 0 and step % self.every == 0

    def __call__(self, run, state: LoopState, u_n, u_nm1) -> bool:
        if not self.due(state.step):
            return False
        self.write(run, state, u_n, u_nm1)
        return True

    def write(self, run, state: LoopState, u_n, u_nm1) -> Path:
        comm = self.comm
        sys_ = run.system
        medium = sys_.medium
        target = self.root / f"step-{state.step:06d}"

        def make() -> None:
            if target.exists():  # a torn attempt at the same step (no meta.json)
                shutil.rmtree(target)
            target.mkdir(parents=True)

        _on_rank0(comm, make)
        qkeys, qdofs = _qp_layout(medium)
        nq = len(qkeys)
        us, ut = _vector_parts(sys_, u_n)
        vs, vt = _vector_parts(sys_, u_nm1)
        arrays = {
            "node_keys": _node_keys(sys_.Vs),
            "u_n": us,
            "u_nm1": vs,
            "qp_keys": qkeys,
            "strain_n": medium.strain_n.x.array.reshape(-1, 3)[qdofs].copy(),
            "stress_n": medium.stress_n.x.array.reshape(-1, 3)[qdofs].copy(),
            "stage_n": medium.stage_n.x.array[qdofs].copy(),
        }
        assert arrays["strain_n"].shape == (nq, 3)
        if ut is not None:
            arrays["tow_node_keys"] = _node_keys(sys_.Vt)
            arrays["t_n"] = ut
            arrays["t_nm1"] = vt
        error = None
        try:
            _save_npz_atomic(target / f"rank-{comm.rank:05d}.npz", arrays)
        except OSError as e:
            error = f"rank {comm.rank}: {e}"
        errors = [e for e in comm.allgather(error) if e]
        if errors:
            raise OSError(f"writing checkpoint {target}: {errors[0]}")

        def finish() -> None:
            with open(target / "frames.pkl", "wb") as fh:
                pickle.dump(state.frames, fh, protocol=pickle.HIGHEST_PROTOCOL)
                fh.flush()
                os.fsync(fh.fileno())
            _fsync_dir(target)

        _on_rank0(comm, finish)
        meta = {
            "format": FORMAT,
            "step": state.step,
            "load": state.load,
            "increment": state.increment,
            "load_nm1": state.load_nm1,
            "newton_iterations": state.newton_iterations,
            "attempts": state.attempts,
            "wall_time": state.wall_time,
            "last_min_jacobian": state.last_min_jacobian,
            "ranks": comm.size,
            "sliding": ut is not None,
            "history": state.history,
            "case": self.case_dict,
        }
        # json writes floats by repr: they read back bit for bit
        write_json_atomic(target / META, meta, comm)

        def prune() -> None:  # older complete checkpoints, and torn ones
            for old in self.root.glob("step-*"):
                if old != target:
                    shutil.rmtree(old, ignore_errors=True)
            _fsync_dir(self.root)

        _on_rank0(comm, prune)
        self.written.append(state.step)
        return target


# --- reading ----------------------------------------------------------------------------


def find_checkpoint(run_dir: str | os.PathLike, comm, field: str = "--restart") -> Path:
    """The newest complete checkpoint of ``run_dir`` (on every rank), or InputError."""
    p = Path(run_dir)

    def work() -> str:
        root = p / CHECKPOINT_DIR
        found = sorted(d for d in root.glob("step-*") if (d / META).is_file())
        if not p.is_dir():
            raise InputError(
                field, f"{p} is not a run directory: must be the --out of an earlier run to go on"
            )
        if not found:
            raise InputError(
                field,
                f"{p} holds no checkpoint ({CHECKPOINT_DIR}/step-*/{META}): must be the "
                "directory of a run that wrote one (output.checkpoint_every >= 1)",
            )
        return str(found[-1])

    return Path(_on_rank0(comm, work))


def read_meta(checkpoint: Path, comm) -> dict:
    def work() -> dict:
        try:
            meta = json.loads((checkpoint / META).read_text())
        except (OSError, ValueError) as e:
            raise InputError("--restart", f"{checkpoint / META}: unreadable ({e})") from None
        if meta.get("format") != FORMAT:
            raise InputError(
                "--restart",
                f"{checkpoint}: format {meta.get('format')!r}: must be {FORMAT!r}",
            )
        return meta

    return _on_rank0(comm, work)


def _first_difference(a: Any, b: Any, path: str = "") -> tuple[str, Any, Any] | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            d = _first_difference(a.get(k), b.get(k), f"{path}.{k}" if path else str(k))
            if d is not None:
                return d
        return None
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return None
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        a, b = list(a), list(b)
    return None if a == b else (path or "case", a, b)


def check_same_case(meta: dict, case_dict: dict) -> None:
    """InputError naming the first field where the case differs from the checkpointed one.

    ``output.checkpoint_every`` may differ (how often to checkpoint from now on).
    """
    saved = json.loads(json.dumps(meta["case"]))
    now = json.loads(json.dumps(case_dict))
    for d in (saved, now):
        d.get("output", {}).pop("checkpoint_every", None)
    diff = _first_difference(now, saved)
    if diff is not None:
        name, new, old = diff
        raise InputError(
            name,
            f"{json.dumps(new)} differs from the checkpointed run's {json.dumps(old)}: "
            "must be the same case as the run being restarted (only "
            "output.checkpoint_every may change)",
        )


def _take(keys_want: np.ndarray, keys: np.ndarray, values: np.ndarray, what: str) -> np.ndarray:
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    pos = np.searchsorted(k, keys_want)
    ok = (pos < len(k)) & (k[np.minimum(pos, len(k) - 1)] == keys_want)
    if not ok.all():
        raise InputError(
            "--restart",
            f"the checkpoint has no {what} for {np.count_nonzero(~ok)} of this mesh's "
            "entries: must be a checkpoint of the same mesh",
        )
    return values[order][pos]


def _rank_data(checkpoint: Path, ranks: int, comm, want: dict[str, np.ndarray]):
    """This rank's arrays: its own file if it holds exactly the wanted keys, else all."""
    own = checkpoint / f"rank-{comm.rank:05d}.npz"
    if comm.rank < ranks:
        with np.load(own) as z:
            data = {k: z[k] for k in z.files}
        if all(k in data and np.array_equal(data[k], v) for k, v in want.items()):
            return data, True
    parts = []
    for r in range(ranks):
        with np.load(checkpoint / f"rank-{r:05d}.npz") as z:
            parts.append({k: z[k] for k in z.files})
    data = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return data, False


def restore(run, checkpoint: Path, meta: dict, u_n, u_nm1) -> LoopState:
    """Put the checkpoint's state into ``run`` (medium history, system state) and the
    vectors ``u_n``, ``u_nm1``; return the loop state. Collective."""
    comm = run.comm
    sys_ = run.system
    medium = sys_.medium
    sliding = _sliding(sys_)
    if bool(meta.get("sliding")) != sliding:
        raise InputError(
            "model.formulation", "differs from the checkpointed run's: must be the same"
        )
    node_keys = _node_keys(sys_.Vs)
    qkeys, qdofs = _qp_layout(medium)
    want = {"node_keys": node_keys, "qp_keys": qkeys}
    if sliding:
        want["tow_node_keys"] = _node_keys(sys_.Vt)
    error = None
    try:
        data, direct = _rank_data(checkpoint, int(meta["ranks"]), comm, want)
    except (OSError, ValueError, KeyError) as e:
        error = f"{checkpoint}: unreadable rank file ({e}): must be a complete checkpoint"
        data, direct = {}, True
    errors = [e for e in comm.allgather(error) if e]
    if errors:
        raise InputError("--restart", errors[0])

    def get(name: str, keys_name: str) -> np.ndarray:
        if direct:
            return data[name]
        return _take(want[keys_name], data[keys_name], data[name], name)

    try:
        arrays = {
            "u_n": get("u_n", "node_keys"),
            "u_nm1": get("u_nm1", "node_keys"),
            "strain_n": get("strain_n", "qp_keys"),
            "stress_n": get("stress_n", "qp_keys"),
            "stage_n": get("stage_n", "qp_keys"),
        }
        if sliding:
            arrays["t_n"] = get("t_n", "tow_node_keys")
            arrays["t_nm1"] = get("t_nm1", "tow_node_keys")
        error = None
    except InputError as e:
        error, arrays = e, {}
    errors = [e for e in comm.allgather(error) if e]
    if errors:
        raise errors[0]
    _set_vector(sys_, u_n, arrays["u_n"], arrays.get("t_n"))
    _set_vector(sys_, u_nm1, arrays["u_nm1"], arrays.get("t_nm1"))
    for fn, name in ((medium.strain_n, "strain_n"), (medium.stress_n, "stress_n")):
        fn.x.array.reshape(-1, 3)[qdofs] = arrays[name]
        fn.x.scatter_forward()
    medium.stage_n.x.array[qdofs] = arrays["stage_n"]
    medium.stage_n.x.scatter_forward()
    medium.reset_step_stage()  # the stage moduli from the restored stages
    sys_.store(u_n)

    def frames() -> list:
        p = checkpoint / "frames.pkl"
        if not p.is_file():
            return []
        with open(p, "rb") as fh:
            return pickle.load(fh)

    fr = _on_rank0(comm, frames) if comm.rank == 0 else _on_rank0(comm, lambda: None)
    return LoopState(
        step=int(meta["step"]),
        load=float(meta["load"]),
        increment=float(meta["increment"]),
        load_nm1=float(meta["load_nm1"]),
        newton_iterations=int(meta["newton_iterations"]),
        attempts=int(meta["attempts"]),
        wall_time=float(meta["wall_time"]),
        last_min_jacobian=float(meta["last_min_jacobian"]),
        history=[dict(r) for r in meta["history"]],
        frames=fr or [],
        vectors=(u_n, u_nm1),
    )
