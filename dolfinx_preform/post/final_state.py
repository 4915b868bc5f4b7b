"""The last converged state of a run as numpy arrays: ``final_state.npz`` in the run directory.

Written by the runner after the load loop (also for a run that stopped early: it is the
last converged step), gathered on rank 0 in an order that does not depend on the number
of MPI ranks (cells by their input index, nodes by their reference coordinates), so a
serial and an ``mpiexec -n 2`` run give the same arrays.

=====================  ==================================================================
array                  meaning (units)
=====================  ==================================================================
nodes                  (N, 3) reference node coordinates, in, sorted by (x, y, z)
displacement           (N, 3) displacement of the membrane nodes, in
quads                  (nc, 4) shell corners (indices into ``nodes``), cyclic order
half_fiber_angle       (nc,) half fiber angle of each crossing shell, deg; NaN elsewhere
tows                   (nt, 2) tow segments (indices into ``nodes``): crossing diagonals
tow_family             (nt,) ``tags.TOW_PLUS`` or ``tags.TOW_MINUS``
elongation             () load level of the state, fraction of L
=====================  ==================================================================
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import tags
from ..results import write_atomic

__all__ = ["FINAL_STATE_FILE", "read_final_state", "write_final_state"]

FINAL_STATE_FILE = "final_state.npz"

# Corner order of a DOLFINx quadrilateral (tensor-product) -> cyclic order.
_CYCLE = [0, 1, 3, 2]


def _gather(run):
    from .measures import cell_node_positions

    mesh = run.preform.membrane
    n = mesh.topology.index_map(2).size_local
    X, x = cell_node_positions(mesh, run.system.u)
    orig = mesh.topology.original_cell_index[:n]
    kind = np.zeros(len(X), np.int32)
    kind[run.preform.membrane_cells.indices] = run.preform.membrane_cells.values
    angle = 0.5 * run.angle.x.array[run.angle.function_space.dofmap.list.ravel()]
    return mesh.comm.gather((orig, X[:n], x[:n], kind[:n], angle[:n]), root=0)


def _assemble(parts, elongation: float) -> dict[str, np.ndarray]:
    orig = np.concatenate([p[0] for p in parts])
    order = np.argsort(orig)
    X = np.concatenate([p[1] for p in parts])[order][:, _CYCLE]
    x = np.concatenate([p[2] for p in parts])[order][:, _CYCLE]
    kind = np.concatenate([p[3] for p in parts])[order]
    angle = np.concatenate([p[4] for p in parts])[order]
    nc = len(X)
    # nodes: the distinct reference corners, sorted by (x, y, z) on a 1e-9 in grid
    key = np.round(X.reshape(-1, 3), 9)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    u = (x - X).reshape(-1, 3)[first]
    quads = inverse.reshape(nc, 4)
    crossing = kind == tags.CROSSING_SHELL
    cross = quads[crossing]
    tows = np.concatenate([cross[:, [0, 2]], cross[:, [1, 3]]])
    family = np.concatenate(
        [np.full(len(cross), tags.TOW_PLUS), np.full(len(cross), tags.TOW_MINUS)]
    ).astype(np.int32)
    return {
        "nodes": X.reshape(-1, 3)[first],
        "displacement": u,
        "quads": quads,
        "half_fiber_angle": np.where(crossing, angle, np.nan),
        "tows": tows,
        "tow_family": family,
        "elongation": np.array(float(elongation)),
    }


def write_final_state(run, path: str | os.PathLike, elongation: float) -> None:
    """Gather the run's current (last converged) state and write it to ``path`` (rank 0,
    atomically). Collective over the run's communicator."""
    parts = _gather(run)
    if run.preform.membrane.comm.rank != 0:
        return
    data = _assemble(parts, elongation)
    write_atomic(path, lambda fh: np.savez(fh, **data))


def read_final_state(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """``final_state.npz`` as a dict of arrays (see the module's table)."""
    with np.load(Path(path)) as f:
        return {k: f[k] for k in f.files}
