"""Restart checkpoints of the load loops: our own files, partition independent.

Every ``output.checkpoint_every`` converged steps (history rows for an explicit run) a
run writes ``DIR/checkpoints/step-NNNNNN/``:

``rank-RRRRR.npz``  one file per rank: the rank's owned values of every per-entity array
                    of the state, each keyed by a global, partition-independent index
                    (``keys:node``: the membrane's input node number; ``keys:tow_node``:
                    the tow mesh's; ``keys:qp``: input cell · points per cell + point of
                    the membrane's quadrature points). For the implicit bias case: the
                    last two converged unknown vectors (in; with sliding tows the tows'
                    own unknowns too) and the transition medium's converged history (every
                    array of its ``snapshot()``: strain, stress in psi, stage, ...); other
                    runs add their own (the drape: the backward-Euler velocity; explicit
                    runs: velocity, acceleration, internal force);
``*.pkl``           rank 0: the deformed-shape frames gathered so far (for the pictures),
                    and whatever else a run keeps on rank 0 only;
``meta.json``       written last, atomically: which key set each array is on, the
                    step-control state, counters, load-loop time, running sums, every
                    history row written so far, the number of ranks and the resolved case.

A checkpoint counts only once its ``meta.json`` exists (every rank file is fsync'ed and
renamed into place before it), so a run killed while writing one falls back to the
previous checkpoint; older complete checkpoints are then removed. Restarting
(:func:`find_checkpoint`, :func:`check_same_case`, :func:`read_arrays`) puts the values
back by their keys: a rank reads its own file when the partition is unchanged (same
ranks, same owned keys) and otherwise every rank file of the checkpoint, so any number of
ranks can restart any checkpoint (at the price of reading all of it on every rank). The
tows carry no state across steps (the MIP force starts from N(u) each step).

:func:`write_checkpoint` and :func:`read_arrays` are the generic pair (any run: its
arrays, their key sets, its meta data); :class:`Checkpointer` and :func:`restore` are the
implicit bias case's use of them. Units: inch, psi, s.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pickle
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import InputError
from .results import _fsync_dir, _on_rank0, write_atomic, write_json_atomic

__all__ = [
    "CHECKPOINT_DIR",
    "FORMAT",
    "Checkpointer",
    "LoopState",
    "check_same_case",
    "find_checkpoint",
    "medium_arrays",
    "node_keys",
    "qp_keys",
    "read_arrays",
    "read_meta",
    "read_pickle",
    "restore",
    "restore_medium",
    "write_checkpoint",
]

CHECKPOINT_DIR = "checkpoints"
META = "meta.json"
FORMAT = "dolfinx_preform-checkpoint-2"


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


# --- keys ---------------------------------------------------------------------------


def node_keys(V) -> np.ndarray:
    """Input node number of each owned dof block of the P1 space ``V``."""
    from .coupling import owned_node_input_indices

    return owned_node_input_indices(V)


_node_keys = node_keys


def _qp_layout(medium) -> tuple[np.ndarray, np.ndarray]:
    """(keys, local dofs) of this rank's owned quadrature points: key = cell·nq + q."""
    mesh = medium.mesh
    n_cells = mesh.topology.index_map(mesh.topology.dim).size_local
    dofs = medium.Q.dofmap.list[:n_cells]  # (cells, nq)
    nq = dofs.shape[1]
    orig = np.asarray(mesh.topology.original_cell_index[:n_cells], dtype=np.int64)
    keys = (orig[:, None] * nq + np.arange(nq)[None, :]).ravel()
    return keys, dofs.ravel()


def qp_keys(medium) -> np.ndarray:
    """Keys of this rank's owned quadrature points of the medium (input cell·nq + q)."""
    return _qp_layout(medium)[0]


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


# --- the medium's history, generically ----------------------------------------------------


def _fields_of(state) -> dict[str, np.ndarray]:
    if dataclasses.is_dataclass(state):
        return {f.name: getattr(state, f.name) for f in dataclasses.fields(state)}
    return dict(state)


def _rebuild(state, values: dict[str, np.ndarray]):
    if dataclasses.is_dataclass(state):
        return dataclasses.replace(state, **values)
    return type(state)(values)


def medium_arrays(medium) -> dict[str, np.ndarray]:
    """Every array of ``medium.snapshot()`` at this rank's owned quadrature points:
    ``"medium.<name>"`` -> (points, block size) on the ``qp`` key set.

    Whatever history the medium keeps goes in (the arrays of its own snapshot), so a
    medium that gains a history variable is checkpointed without changes here."""
    _keys, qdofs = _qp_layout(medium)
    n_local = medium.Q.dofmap.index_map.size_local + medium.Q.dofmap.index_map.num_ghosts
    out = {}
    for name, a in _fields_of(medium.snapshot()).items():
        a = np.asarray(a)
        if a.size % n_local:
            raise ValueError(f"medium history {name!r}: {a.size} values on {n_local} points")
        out[f"medium.{name}"] = a.reshape(n_local, -1)[qdofs].copy()
    return out


def restore_medium(medium, arrays: dict[str, np.ndarray]) -> None:
    """Put :func:`medium_arrays` (in this rank's owned-point order) back into ``medium``
    through its ``restore()``; ghost points get their owners' values. Collective."""
    import dolfinx.fem as fem

    _keys, qdofs = _qp_layout(medium)
    n_local = medium.Q.dofmap.index_map.size_local + medium.Q.dofmap.index_map.num_ghosts
    state = medium.snapshot()
    now = _fields_of(state)
    missing = [n for n in now if f"medium.{n}" not in arrays]
    if missing:
        raise InputError(
            "--restart",
            f"the checkpoint holds no medium history {missing[0]!r}: must be a checkpoint "
            "of this version's transition medium",
        )
    tmp = fem.Function(medium.Q)
    new = {}
    for name, a in now.items():
        full = np.array(a, copy=True)
        blocks = full.reshape(n_local, -1)
        blocks[qdofs] = np.asarray(arrays[f"medium.{name}"]).reshape(len(qdofs), -1)
        for c in range(blocks.shape[1]):  # ghost points from their owners
            tmp.x.array[:] = blocks[:, c]
            tmp.x.scatter_forward()
            blocks[:, c] = tmp.x.array
        new[name] = full
    medium.restore(_rebuild(state, new))


# --- writing ----------------------------------------------------------------------------


def _save_npz_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    write_atomic(path, lambda fh: np.savez(fh, **arrays))


def _pickle_durable(path: Path, obj) -> None:
    with open(path, "wb") as fh:
        pickle.dump(obj, fh, protocol=pickle.HIGHEST_PROTOCOL)
        fh.flush()
        os.fsync(fh.fileno())


def write_checkpoint(
    root: str | os.PathLike,
    step: int,
    comm,
    *,
    keys: dict[str, np.ndarray],
    arrays: dict[str, tuple[str, np.ndarray]],
    meta: dict,
    rank0: dict[str, Any] | None = None,
) -> Path:
    """Write the checkpoint ``root/step-NNNNNN`` and remove older ones. Collective.

    ``keys``: key set name -> this rank's owned keys (int64); ``arrays``: name ->
    (key set, values whose first axis follows those keys); ``meta``: JSON data (the
    format, step, ranks and array layout are added); ``rank0``: name -> object pickled
    by rank 0 into ``name.pkl`` (what only rank 0 holds). ``meta.json`` is written last.
    """
    root = Path(root)
    target = root / f"step-{step:06d}"

    def make() -> None:
        if target.exists():  # a torn attempt at the same step (no meta.json)
            shutil.rmtree(target)
        target.mkdir(parents=True)

    _on_rank0(comm, make)
    data = {f"keys:{k}": np.asarray(v, dtype=np.int64) for k, v in keys.items()}
    for name, (kset, values) in arrays.items():
        assert len(values) == len(data[f"keys:{kset}"]), name
        data[name] = values
    error = None
    try:
        _save_npz_atomic(target / f"rank-{comm.rank:05d}.npz", data)
    except OSError as e:
        error = f"rank {comm.rank}: {e}"
    errors = [e for e in comm.allgather(error) if e]
    if errors:
        raise OSError(f"writing checkpoint {target}: {errors[0]}")

    def finish() -> None:
        for name, obj in (rank0 or {}).items():
            _pickle_durable(target / f"{name}.pkl", obj)
        _fsync_dir(target)

    _on_rank0(comm, finish)
    full = {
        "format": FORMAT,
        "step": int(step),
        "ranks": comm.size,
        "layout": {name: kset for name, (kset, _v) in arrays.items()},
        **meta,
    }
    # json writes floats by repr: they read back bit for bit
    write_json_atomic(target / META, full, comm)

    def prune() -> None:  # older complete checkpoints, and torn ones
        for old in root.glob("step-*"):
            if old != target:
                shutil.rmtree(old, ignore_errors=True)
        _fsync_dir(root)

    _on_rank0(comm, prune)
    return target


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
        sys_ = run.system
        medium = sys_.medium
        us, ut = _vector_parts(sys_, u_n)
        vs, vt = _vector_parts(sys_, u_nm1)
        keys = {"node": node_keys(sys_.Vs), "qp": qp_keys(medium)}
        arrays = {"u_n": ("node", us), "u_nm1": ("node", vs)}
        arrays.update({k: ("qp", v) for k, v in medium_arrays(medium).items()})
        if ut is not None:
            keys["tow_node"] = node_keys(sys_.Vt)
            arrays["t_n"] = ("tow_node", ut)
            arrays["t_nm1"] = ("tow_node", vt)
        meta = {
            "load": state.load,
            "increment": state.increment,
            "load_nm1": state.load_nm1,
            "newton_iterations": state.newton_iterations,
            "attempts": state.attempts,
            "wall_time": state.wall_time,
            "last_min_jacobian": state.last_min_jacobian,
            "sliding": ut is not None,
            "history": state.history,
            "case": self.case_dict,
        }
        target = write_checkpoint(
            self.root,
            state.step,
            self.comm,
            keys=keys,
            arrays=arrays,
            meta=meta,
            rank0={"frames": state.frames},
        )
        self.written.append(state.step)
        return target


# --- reading ----------------------------------------------------------------------------


def newest_checkpoint(run_dir: str | os.PathLike) -> Path | None:
    """The newest complete checkpoint of ``run_dir`` (one with its ``meta.json``, which
    is written last), by step number, or None; this process only. A torn newer one (a
    run killed while writing it) is passed over."""
    found = [d for d in (Path(run_dir) / CHECKPOINT_DIR).glob("step-*") if (d / META).is_file()]
    steps = [(int(d.name[5:]), d) for d in found if d.name[5:].isdigit()]
    return max(steps)[1] if steps else None


def find_checkpoint(run_dir: str | os.PathLike, comm, field: str = "--restart") -> Path:
    """The newest complete checkpoint of ``run_dir`` (on every rank), or InputError."""
    p = Path(run_dir)

    def work() -> str:
        found = newest_checkpoint(p)
        if not p.is_dir():
            raise InputError(
                field, f"{p} is not a run directory: must be the --out of an earlier run to go on"
            )
        if found is None:
            raise InputError(
                field,
                f"{p} holds no checkpoint ({CHECKPOINT_DIR}/step-*/{META}): must be the "
                "directory of a run that wrote one (output.checkpoint_every >= 1)",
            )
        return str(found)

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


def _fill_missing(saved: dict, defaults: dict) -> None:
    """Give ``saved`` the ``defaults`` of the keys it lacks, in place (recursively)."""
    for k, v in defaults.items():
        if k not in saved:
            saved[k] = v
        elif isinstance(v, dict) and isinstance(saved[k], dict):
            _fill_missing(saved[k], v)


def _legacy(saved: dict) -> dict:
    """The values of keys whose default changed what a run does when they came in: a
    checkpoint written before them ran as these say. The drape's ``tools.friction_law``
    (friction was the slip-rate law before "stick_slip", session 9),
    ``solver.symmetry_method`` (the symmetry was a penalty tie before "eliminate",
    session 10) and ``solver.impose_symmetry`` itself (false before it defaulted to true
    on a square implicit blank, session 17), where they made a difference."""
    if saved.get("case") != "drape":
        return {}
    out: dict = {}
    if saved.get("tools", {}).get("friction", 0.0) > 0.0:
        out["tools"] = {"friction_law": "slip_rate"}
    solver = saved.get("solver", {})
    if solver.get("impose_symmetry") is True:
        out["solver"] = {"symmetry_method": "penalty"}
    elif "impose_symmetry" not in solver:
        out["solver"] = {"impose_symmetry": False}
    return out


def check_same_case(meta: dict, case_dict: dict) -> None:
    """InputError naming the first field where the case differs from the checkpointed one.

    ``output.checkpoint_every`` may differ (how often to checkpoint from now on). A key
    the checkpointed run did not have yet (written by an older version) counts as its
    default, which keeps the old behaviour, except where the new default changed it
    (:func:`_legacy`): there it counts as what the run did.
    """
    from .config import case_to_dict, load_case

    saved = json.loads(json.dumps(meta["case"]))
    now = json.loads(json.dumps(case_dict))
    _fill_missing(saved, _legacy(saved))
    _fill_missing(saved, json.loads(json.dumps(case_to_dict(load_case(now["case"])))))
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


def read_arrays(
    checkpoint: Path, meta: dict, comm, keys: dict[str, np.ndarray]
) -> tuple[dict[str, np.ndarray], bool]:
    """Every array of the checkpoint in this rank's order of ``keys`` (key set name ->
    owned keys, as given to :func:`write_checkpoint`), and whether the partition is the
    checkpoint's on every rank (then per-rank values, e.g. local sums, may be reused).
    A missing or torn rank file, or a mesh entity the checkpoint lacks, is an
    InputError on every rank. Collective."""
    want = {f"keys:{k}": np.asarray(v, dtype=np.int64) for k, v in keys.items()}
    layout = meta.get("layout", {})
    error = None
    try:
        data, direct = _rank_data(checkpoint, int(meta["ranks"]), comm, want)
    except (OSError, ValueError, KeyError) as e:
        error = f"{checkpoint}: unreadable rank file ({e}): must be a complete checkpoint"
        data, direct = {}, True
    errors = [e for e in comm.allgather(error) if e]
    if errors:
        raise InputError("--restart", errors[0])
    out: dict[str, np.ndarray] = {}
    error = None
    try:
        for name, kset in layout.items():
            if kset not in keys:
                continue
            if f"keys:{kset}" not in data or name not in data:
                raise InputError(
                    "--restart", f"{checkpoint}: no {name!r} in the rank files: must be complete"
                )
            if direct:
                out[name] = data[name]
            else:
                out[name] = _take(want[f"keys:{kset}"], data[f"keys:{kset}"], data[name], name)
    except InputError as e:
        error = e
    errors = [e for e in comm.allgather(error) if e]
    if errors:
        raise errors[0]
    return out, bool(comm.allreduce(direct, op=_land()))


def _land():
    from mpi4py import MPI

    return MPI.LAND


def read_pickle(checkpoint: Path, name: str, comm, default=None):
    """Rank 0's ``name.pkl`` of the checkpoint on every rank (``default`` if absent)."""

    def work():
        p = checkpoint / f"{name}.pkl"
        if not p.is_file():
            return default
        with open(p, "rb") as fh:
            return pickle.load(fh)

    return _on_rank0(comm, work)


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
    keys = {"node": node_keys(sys_.Vs), "qp": qp_keys(medium)}
    if sliding:
        keys["tow_node"] = node_keys(sys_.Vt)
    arrays, _same = read_arrays(checkpoint, meta, comm, keys)
    _set_vector(sys_, u_n, arrays["u_n"], arrays.get("t_n"))
    _set_vector(sys_, u_nm1, arrays["u_nm1"], arrays.get("t_nm1"))
    restore_medium(medium, arrays)
    sys_.store(u_n)
    frames = read_pickle(checkpoint, "frames", comm, default=[])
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
        frames=frames or [],
        vectors=(u_n, u_nm1),
    )
