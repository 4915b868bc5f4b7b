"""Per-cell measures of a deformed preform (numpy on each rank's cells).

Quad corners in DOLFINx's reference order are v0 = (0,0), v1 = (1,0), v2 = (0,1),
v3 = (1,1); the tows of a crossing shell are its diagonals v0–v3 (+) and v1–v2 (−).

* **corner Jacobians**: at each corner k of the cyclic order v0, v1, v3, v2, the signed
  area of the parallelogram of its two edges relative to the undeformed one,
  ((x_next − x_k) × (x_prev − x_k)) · n̂ / the same in the reference (n̂ the current
  cell normal, from the cross product of the diagonals). A quad is convex iff all four
  are > 0; the run is valid only while every quad is (issue 3).
* **sliding**: the distance between the material points of the two tows that coincided
  at the crossing in the undeformed preform, the midpoints of the two diagonals:
  |(x0 + x3)/2 − (x1 + x2)/2| (in). It is the quad's hourglass (keystone) mode: zero for
  any affine deformation, i.e. for pure scissoring.
"""

from __future__ import annotations

import numpy as np

from .. import compat

__all__ = ["cell_node_positions", "corner_jacobians", "crossing_sliding"]

_CYCLE = np.array([0, 1, 3, 2])


def cell_node_positions(mesh, u=None) -> tuple[np.ndarray, np.ndarray]:
    """(X, x): reference and current node positions per local cell, shape (nc, 4, 3)."""
    gdof = compat.geometry_dofmap(mesh)
    X = mesh.geometry.x[gdof]
    if u is None:
        return X, X.copy()
    V = u.function_space
    bs = V.dofmap.index_map_bs
    vals = u.x.array.reshape(-1, bs)[V.dofmap.list]
    return X, X + vals


def _corner_areas(x, n):
    xc = x[:, _CYCLE]
    nxt = np.roll(xc, -1, axis=1) - xc
    prv = np.roll(xc, 1, axis=1) - xc
    return np.einsum("ckj,cj->ck", np.cross(nxt, prv), n)


def _normal(x):
    n = np.cross(x[:, 3] - x[:, 0], x[:, 2] - x[:, 1])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(norm > 0, norm, 1.0)


def corner_jacobians(mesh, u=None) -> np.ndarray:
    """(nc, 4) corner area ratios of this rank's cells (see the module docstring)."""
    X, x = cell_node_positions(mesh, u)
    return _corner_areas(x, _normal(x)) / _corner_areas(X, _normal(X))


def crossing_sliding(mesh, u=None) -> np.ndarray:
    """(nc,) distance (in) between the diagonals' midpoints of each local cell."""
    _, x = cell_node_positions(mesh, u)
    return 0.5 * np.linalg.norm(x[:, 0] + x[:, 3] - x[:, 1] - x[:, 2], axis=1)
