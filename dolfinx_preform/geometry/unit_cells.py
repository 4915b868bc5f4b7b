"""The thesis' earlier unit cells (§2.4.1 and §2.4.3), as documented reconstructions.

The thesis describes these meshes in prose only (its Figures 10, 11 and 17–19 are
missing from the text we have); what follows is our reading of that prose. Every
assumption we had to make is marked *assumption*. Units: inch, angles in degrees.

Both builders return a :class:`UnitCellMesh` with the same fields as the checkerboard's
:class:`~.checkerboard.CheckerboardMesh` (nodes, quads, quad kinds, tows with their
families and tow ids, clamp and free-edge tags, nodes on no tow), so that
:func:`unit_cell_model` / :func:`write_unit_cell_msh` write the same physical groups and
:func:`dolfinx_preform.mesh.load_preform` and the coupled system take them unchanged.

Rack-edge pinned model (thesis §2.4.1, p. 24–26; §3.4.1, p. 52)
----------------------------------------------------------------
"The unit cell is formed of 1 shell element and 4 truss elements ... The shell element
... is shaped like a rhombus with the tows going along the sides and pinned at the
corners. The tows ... have a common node at the intersection". The edges "resemble the
teeth of a rack". Reconstruction:

* nodes are the tow crossings: the points (a·hx/2, b·hy/2), a + b even, of a centred
  rectangular lattice, with hy = hx·tan θ0, so that the lattice lines through
  neighbouring nodes make ±θ0 with the load axis x;
* a shell is the rhombus with vertices (a ± 1, b), (a, b ± 1) around each centre (a, b),
  a + b odd, 1 ≤ a ≤ 2nx − 1, 1 ≤ b ≤ 2ny − 1: the rhombi tile the specimen and every
  edge of the specimen is serrated (the rack's teeth). Each rhombus has diagonals hx
  along x and hy along y; its sides are the tow segments;
* tow segments are the rhombus sides, each listed once (a side is shared by two
  rhombi, so a unit cell of "1 shell + 4 trusses" drawn apart as in Fig. 10 assembles
  to about 2 trusses per shell); + tows run (a, b) → (a+1, b+1), − tows
  (a, b+1) → (a+1, b); tows share nodes at every crossing (*pinned*);
* *assumption*: the clamps grip the whole first row of teeth at each end, i.e. the
  nodes with x ≤ hx/2 (left) and x ≥ L − hx/2 (right); their edges are the clamp
  edges. The free edges are the serrated sides near y = 0 and y = W;
* *assumption*: the thesis does not give the tow spacing; ``cell`` = hx is a parameter.
  The perpendicular spacing of parallel tows is hx·sin θ0 (the rhombus side
  hx / (2 cos θ0) times sin 2θ0). The shells all get the tag ``CROSSING_SHELL`` (every
  rhombus is bounded by tows of both families).
* nodes not on any rhombus (the four corners of the lattice's bounding box) are
  dropped; every node, the tips of the teeth included, lies on a tow of each family.

The thesis' preform is 8 × 4 in at ±50°. With whole numbers of rhombi along both sides
the angle is θ0 = atan(nx·W / (ny·L)): :meth:`RackEdgeSpec.from_counts` builds it that
way (31 × 13 rhombus rows give 50.01° on 8 × 4 in).

Tongue and groove model (thesis §2.4.3, p. 28–30; §3.4.2, p. 53–54)
--------------------------------------------------------------------
"the unit cell is made up of 4 two noded line elements and 4 four noded quad elements",
"the four line elements in the unit cell are not connected to each other", "each shell
element has a tow connected to each of its nodes", "the length of the truss elements is
twice the length of the diagonals of the shell elements", so "the truss elements at the
edges need to be trimmed" and "the tows had to be pinned at the point of intersection at
the edges"; an 8 × 16 in preform had 1153 shells and 1223 trusses. Reconstruction:

* the checkerboard's grid: nx × ny quads hx × hy (hy = hx·tan θ0) in z = 0;
* *assumption*: + tows own the nodes of the even columns i, − tows those of the odd
  columns. A + tow segment runs (i, j) → (i+2, j+2) (i even), a − segment
  (i, j) → (i+2, j−2) (i odd): two quad diagonals long; it passes over the node in its
  middle, which belongs to a tow of the other family, *without* being connected to it
  (the "tongue" of one tow lying in the "groove" of the other). Every quad then carries
  half of a + segment and half of a − segment on its two diagonals; a 2 × 2-quad cell
  holds 4 segments and 4 quads, the thesis' unit cell;
* where a full segment would leave the specimen it is trimmed to one diagonal, ending on
  the edge node in the middle of the untrimmed segment, which is a node of the other
  family: these edge tows are pinned to the other family (the thesis' "pinned at the
  point of intersection at the edges"); nowhere else do two tows share a node;
* the quads' tow-to-node connectivity is not symmetric about the tows: on each diagonal
  one end is the node its segment is attached to, the other end only lies under it.
  That asymmetry is what the thesis blames for the cyclic non-uniform ε_xx;
* quads get the tag ``CROSSING_SHELL`` (both diagonals lie on tows); tow segments of
  two diagonals span two quads, so the tow tangent couples nodes that share no quad
  (:attr:`UnitCellMesh.tow_spans_quads`; :class:`~..cases.unit_cell_study.
  UnitCellBiasExtension` lets the Jacobian take those entries).
* counts at h = 1/3 in on 16 × 8 in (48 × 24 quads): 1152 shells and 1223 trusses
  (1081 full, 142 trimmed); the thesis reports 1153 shells and 1223 trusses, so this
  reading reproduces its truss count exactly and its shell count to one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import tags
from ..checks import in_open_interval, integer_ratio, positive
from ..exceptions import InputError
from .checkerboard import MAX_CELLS

__all__ = [
    "RackEdgeSpec",
    "TongueGrooveSpec",
    "UnitCellMesh",
    "rack_edge_arrays",
    "tongue_groove_arrays",
    "unit_cell_model",
    "write_unit_cell_msh",
]

#: The two earlier unit cells the builders know, by the names the study uses.
KINDS = ("rack-edge-pinned", "tongue-groove")


def _grid(length, width, cell, fiber_angle, min_cells: int):
    length = positive("length", length, "in")
    width = positive("width", width, "in")
    cell = positive("cell", cell, "in")
    theta = in_open_interval("fiber_angle", fiber_angle, 0.0, 90.0, "deg")
    nx = integer_ratio("cell", length, cell, "length")
    hy = cell * math.tan(math.radians(theta))
    ny = integer_ratio("cell", width, hy, "width", "cell heights hx·tan(fiber_angle)")
    if nx < min_cells or ny < min_cells:
        raise InputError("cell", f"{nx} × {ny} cells: must be at least {min_cells} along each side")
    if nx * ny > MAX_CELLS:
        raise InputError("cell", f"{nx} × {ny} cells: at most {MAX_CELLS} cells allowed")
    return length, width, cell, theta, nx, ny


@dataclass(frozen=True, slots=True)
class RackEdgeSpec:
    """Parameters of a rack-edge pinned preform (thesis §2.4.1).

    Attributes:
        length: specimen length L along the load axis x (in), > 0.
        width: specimen width W along y (in), > 0.
        cell: rhombus diagonal hx along x (in), > 0; must divide ``length``.
        fiber_angle: initial half fiber angle θ0 (degrees) between a tow and x, in
            (0, 90); the rhombus diagonal along y, hx·tan θ0, must divide ``width``.
    """

    length: float  # in
    width: float  # in
    cell: float  # in
    fiber_angle: float = 50.0  # degrees
    nx: int = field(init=False)
    ny: int = field(init=False)

    def __post_init__(self):
        values = _grid(self.length, self.width, self.cell, self.fiber_angle, 1)
        nx, ny = values[4], values[5]
        if nx * ny < 2:
            raise InputError(
                "cell", f"{nx} × {ny} cells: must be at least 2 cells (else no whole rhombus fits)"
            )
        for name, value in zip(
            ("length", "width", "cell", "fiber_angle", "nx", "ny"), values, strict=True
        ):
            object.__setattr__(self, name, value)

    @classmethod
    def from_counts(cls, length: float, width: float, nx: int, ny: int) -> RackEdgeSpec:
        """``nx`` × ``ny`` rhombus rows on L × W: θ0 = atan(nx·W / (ny·L)) (degrees)."""
        length = positive("length", length, "in")
        width = positive("width", width, "in")
        for name, n in (("nx", nx), ("ny", ny)):
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
                raise InputError(name, f"{n!r} must be a whole number >= 1")
        theta = math.degrees(math.atan2(nx * width, ny * length))
        return cls(length, width, length / nx, theta)

    @property
    def hx(self) -> float:
        """Rhombus diagonal along x (in)."""
        return self.length / self.nx

    @property
    def hy(self) -> float:
        """Rhombus diagonal along y (in)."""
        return self.width / self.ny

    @property
    def tow_spacing(self) -> float:
        """Perpendicular spacing of parallel tows (in): hx·sin θ0."""
        return self.hx * math.sin(math.radians(self.fiber_angle))


@dataclass(frozen=True, slots=True)
class TongueGrooveSpec:
    """Parameters of a tongue-and-groove preform (thesis §2.4.3).

    Attributes:
        length: specimen length L along x (in), > 0.
        width: specimen width W along y (in), > 0.
        cell: quad length hx along x (in), > 0; must divide ``length`` into >= 2 cells.
        fiber_angle: θ0 (degrees) in (0, 90); hx·tan θ0 must divide ``width`` into >= 2.
    """

    length: float  # in
    width: float  # in
    cell: float  # in
    fiber_angle: float = 45.0  # degrees
    nx: int = field(init=False)
    ny: int = field(init=False)

    def __post_init__(self):
        values = _grid(self.length, self.width, self.cell, self.fiber_angle, 2)
        for name, value in zip(
            ("length", "width", "cell", "fiber_angle", "nx", "ny"), values, strict=True
        ):
            object.__setattr__(self, name, value)

    @property
    def hx(self) -> float:
        return self.length / self.nx

    @property
    def hy(self) -> float:
        return self.width / self.ny

    @property
    def tow_spacing(self) -> float:
        """Perpendicular spacing of parallel tows (in): 2 hx sin θ0, as the checkerboard."""
        return 2.0 * self.hx * math.sin(math.radians(self.fiber_angle))


@dataclass(frozen=True)
class UnitCellMesh:
    """Arrays of a unit-cell preform, 0-based node indices (as ``CheckerboardMesh``).

    Attributes:
        spec: the parameters.
        kind: ``"rack-edge-pinned"`` or ``"tongue-groove"``.
        nodes: (N, 3) coordinates (in).
        quads: (nq, 4) corner nodes, counter-clockwise (gmsh order).
        quad_kind: (nq,) shell tags (``tags.CROSSING_SHELL``).
        tows: (nt, 2) truss end nodes, ordered along +x.
        tow_family: (nt,) ``tags.TOW_PLUS`` or ``tags.TOW_MINUS``.
        tow_id: (nt,) which tow a segment belongs to (b − a for + tows, a + b for −).
        edges: boundary edges (ne, 2) per edge tag (clamps and free edges).
        nodes_without_tow: nodes on no tow (none for these builders).
        pinned_nodes: nodes shared by tows of both families.
        tow_spans_quads: True when a tow segment's ends share no quad.
    """

    spec: RackEdgeSpec | TongueGrooveSpec
    kind: str
    nodes: np.ndarray
    quads: np.ndarray
    quad_kind: np.ndarray
    tows: np.ndarray
    tow_family: np.ndarray
    tow_id: np.ndarray
    edges: dict[int, np.ndarray]
    nodes_without_tow: np.ndarray
    pinned_nodes: np.ndarray
    tow_spans_quads: bool


def _shared_nodes(tows, family) -> np.ndarray:
    on = np.zeros((int(tows.max()) + 1, 2), bool)
    for col, fam in enumerate((tags.TOW_PLUS, tags.TOW_MINUS)):
        on[tows[family == fam].ravel(), col] = True
    return np.flatnonzero(on.all(axis=1)).astype(np.int64)


def _boundary_edges(quads: np.ndarray) -> np.ndarray:
    """Edges (sorted node pairs) that belong to exactly one quad."""
    e = np.concatenate([quads[:, [k, (k + 1) % 4]] for k in range(4)])
    e = np.sort(e, axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    return uniq[counts == 1]


def _edge_tags(nodes, quads, spec, x_clamp: float) -> dict[int, np.ndarray]:
    """Boundary edges split into clamps (both ends within ``x_clamp`` of an end) and
    free edges (the rest, by the side of y their midpoint is on)."""
    be = _boundary_edges(quads)
    x = nodes[be][:, :, 0]
    y = nodes[be][:, :, 1].mean(axis=1)
    tol = 1e-9 * spec.length
    left = np.all(x <= x_clamp + tol, axis=1)
    right = np.all(x >= spec.length - x_clamp - tol, axis=1)
    rest = ~(left | right)
    bottom = rest & (y <= spec.width / 2)
    top = rest & (y > spec.width / 2)
    return {
        tags.CLAMP_LEFT: be[left].astype(np.int64),
        tags.CLAMP_RIGHT: be[right].astype(np.int64),
        tags.FREE_BOTTOM: be[bottom].astype(np.int64),
        tags.FREE_TOP: be[top].astype(np.int64),
    }


def rack_edge_arrays(spec: RackEdgeSpec) -> UnitCellMesh:
    """Nodes, rhombus shells, pinned tows and edges of a rack-edge pinned preform."""
    nx, ny = spec.nx, spec.ny
    # lattice nodes (a, b), a + b even, numbered row by row; unused corners dropped below
    a, b = np.meshgrid(np.arange(2 * nx + 1), np.arange(2 * ny + 1))
    a, b = a.ravel(), b.ravel()
    keep = (a + b) % 2 == 0
    lut = -np.ones((2 * ny + 1, 2 * nx + 1), np.int64)
    lut[b[keep], a[keep]] = np.arange(int(keep.sum()))
    xy = np.stack([spec.length * a[keep] / (2 * nx), spec.width * b[keep] / (2 * ny)], axis=1)

    ca, cb = np.meshgrid(np.arange(1, 2 * nx), np.arange(1, 2 * ny))
    ca, cb = ca.ravel(), cb.ravel()
    centre = (ca + cb) % 2 == 1
    ca, cb = ca[centre], cb[centre]
    # counter-clockwise: bottom, right, top, left vertex
    quads = np.stack([lut[cb - 1, ca], lut[cb, ca + 1], lut[cb + 1, ca], lut[cb, ca - 1]], axis=1)
    plus = np.concatenate(
        [
            np.stack([lut[cb, ca - 1], lut[cb + 1, ca]], 1),
            np.stack([lut[cb - 1, ca], lut[cb, ca + 1]], 1),
        ]
    )
    minus = np.concatenate(
        [
            np.stack([lut[cb, ca - 1], lut[cb - 1, ca]], 1),
            np.stack([lut[cb + 1, ca], lut[cb, ca + 1]], 1),
        ]
    )
    plus, minus = np.unique(plus, axis=0), np.unique(minus, axis=0)

    # drop lattice nodes on no rhombus (the bounding box's corners) and renumber
    used = np.zeros(len(xy), bool)
    used[quads.ravel()] = True
    new = -np.ones(len(xy), np.int64)
    new[used] = np.arange(int(used.sum()))
    nodes = np.zeros((int(used.sum()), 3))
    nodes[:, :2] = xy[used]
    quads, plus, minus = new[quads], new[plus], new[minus]
    tows = np.concatenate([plus, minus]).astype(np.int64)
    family = np.concatenate(
        [np.full(len(plus), tags.TOW_PLUS), np.full(len(minus), tags.TOW_MINUS)]
    ).astype(np.int32)
    # tow ids from the lattice coordinates of the first node: b − a (+), a + b (−)
    ai = np.rint(nodes[:, 0] / (spec.hx / 2)).astype(np.int64)
    bi = np.rint(nodes[:, 1] / (spec.hy / 2)).astype(np.int64)
    first = tows[:, 0]
    tow_id = np.where(family == tags.TOW_PLUS, bi[first] - ai[first], ai[first] + bi[first])
    return UnitCellMesh(
        spec=spec,
        kind="rack-edge-pinned",
        nodes=nodes,
        quads=quads.astype(np.int64),
        quad_kind=np.full(len(quads), tags.CROSSING_SHELL, np.int32),
        tows=tows,
        tow_family=family,
        tow_id=tow_id.astype(np.int64),
        edges=_edge_tags(nodes, quads, spec, spec.hx / 2),
        nodes_without_tow=np.empty(0, np.int64),
        pinned_nodes=_shared_nodes(tows, family),
        tow_spans_quads=False,
    )


def tongue_groove_arrays(spec: TongueGrooveSpec) -> UnitCellMesh:
    """Nodes, quads, two-diagonal tows (trimmed at the edges) of a tongue-and-groove
    preform."""
    nx, ny = spec.nx, spec.ny
    ii, jj = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1))
    nodes = np.zeros(((nx + 1) * (ny + 1), 3))
    nodes[:, 0] = (spec.length * ii / nx).ravel()
    nodes[:, 1] = (spec.width * jj / ny).ravel()

    def nid(i, j):
        return j * (nx + 1) + i

    qi, qj = np.meshgrid(np.arange(nx), np.arange(ny))
    qi, qj = qi.ravel(), qj.ravel()
    quads = np.stack([nid(qi, qj), nid(qi + 1, qj), nid(qi + 1, qj + 1), nid(qi, qj + 1)], 1)

    # which segment covers each quad's + diagonal (i, j)-(i+1, j+1): the one that starts
    # at the even-column end of that diagonal; likewise for the − diagonal (i, j+1)-(i+1, j)
    segs, fams = {}, {}

    def add(fam, start, end):
        key = (fam, start, end)
        segs[key] = None
        fams[key] = fam

    for i, j in zip(qi.tolist(), qj.tolist(), strict=True):
        # + diagonal: from the even-column node along (+1, +1)
        s = (i, j) if i % 2 == 0 else (i - 1, j - 1)
        e = (s[0] + 2, s[1] + 2)
        if 0 <= s[0] and 0 <= s[1] and e[0] <= nx and e[1] <= ny:
            add(tags.TOW_PLUS, s, e)
        else:  # trimmed to this quad's diagonal
            add(tags.TOW_PLUS, (i, j), (i + 1, j + 1))
        # − diagonal: from the odd-column node along (+1, −1)
        # (the odd-column end is (i, j+1) for odd i, else (i+1, j), the right end)
        s = (i, j + 1) if i % 2 == 1 else (i - 1, j + 2)
        e = (s[0] + 2, s[1] - 2)
        if 0 <= s[0] and s[1] <= ny and e[0] <= nx and e[1] >= 0:
            add(tags.TOW_MINUS, s, e)
        else:
            add(tags.TOW_MINUS, (i, j + 1), (i + 1, j))
    keys = list(segs)
    tows = np.array([[nid(*k[1]), nid(*k[2])] for k in keys], np.int64)
    family = np.array([k[0] for k in keys], np.int32)
    start = np.array([k[1] for k in keys], np.int64)
    tow_id = np.where(family == tags.TOW_PLUS, start[:, 1] - start[:, 0], start[:, 0] + start[:, 1])
    order = np.lexsort((tows[:, 0], tow_id, family))
    tows, family, tow_id = tows[order], family[order], tow_id[order]
    return UnitCellMesh(
        spec=spec,
        kind="tongue-groove",
        nodes=nodes,
        quads=quads.astype(np.int64),
        quad_kind=np.full(len(quads), tags.CROSSING_SHELL, np.int32),
        tows=tows,
        tow_family=family,
        tow_id=tow_id.astype(np.int64),
        edges=_edge_tags(nodes, quads, spec, 0.0),
        nodes_without_tow=np.empty(0, np.int64),
        pinned_nodes=_shared_nodes(tows, family),
        tow_spans_quads=True,
    )


def unit_cell_arrays(spec: RackEdgeSpec | TongueGrooveSpec) -> UnitCellMesh:
    """The arrays of either unit cell, by the type of ``spec``."""
    if isinstance(spec, RackEdgeSpec):
        return rack_edge_arrays(spec)
    if isinstance(spec, TongueGrooveSpec):
        return tongue_groove_arrays(spec)
    raise TypeError(f"not a unit-cell spec: {type(spec).__name__}")


def unit_cell_model(spec, comm=None, rank: int = 0, name: str = "preform"):
    """Build the unit cell of ``spec`` as the current gmsh model (inside
    :func:`~.gmsh_model.gmsh_session` on ``rank``); ``None`` on the other ranks."""
    if comm is not None and comm.rank != rank:
        return None
    import gmsh

    from .gmsh_model import _add_preform

    return _add_preform(gmsh, unit_cell_arrays(spec), name)


def write_unit_cell_msh(spec, path, comm=None, rank: int = 0):
    """Write the unit cell of ``spec`` to ``path`` (ASCII MSH 4.1, on ``rank`` only);
    returns its :class:`UnitCellMesh` there and ``None`` elsewhere."""
    if comm is not None and comm.rank != rank:
        return None
    from pathlib import Path

    from .gmsh_model import _add_preform, gmsh_session, write_msh

    uc = unit_cell_arrays(spec)
    with gmsh_session() as gmsh:
        _add_preform(gmsh, uc, Path(path).stem)
        write_msh(gmsh.model, path)
        gmsh.model.remove()
    return uc
