"""The thesis' checkerboard preform: tows on the diagonals of every other quad.

Geometry (BRIEF §2; the thesis' own figures are missing): an axis-aligned grid of
``nx × ny`` quads in the z = 0 plane, x along the load axis, cell ``hx × hy`` with
``hy = hx · tan θ0`` so that the cell diagonals make ±θ0 with the x axis (θ0 = 45° gives
square cells). Node (i, j) is *black* when i + j is even, *white* otherwise.

* a +θ0 tow runs through black nodes, (i, j) → (i+1, j+1);
* a −θ0 tow runs through white nodes, (i, j+1) → (i+1, j);
* so the quads whose lower-left node is black carry *both* diagonals as 2-node truss
  elements (crossing at the quad centre without a shared node), the others carry none.

Consequences, all tested:

* truss elements = quads (``nx · ny`` of each when ``nx · ny`` is even): 16 × 8 in at
  h = 1/6 in gives 4608 + 4608, 8 × 8 in gives 2304 + 2304, the thesis' counts;
* no node is shared by two tows: a black node lies only on the + tow ``j − i = const``,
  a white node only on the − tow ``i + j = const``;
* the perpendicular spacing of parallel tows is ``2 hx sin θ0`` (h√2 for square cells);
* **corner nodes that lie on no tow**: a black corner at the end of an anti-diagonal
  ((0, ny) or (nx, 0)) and a white corner at the end of a main diagonal ((0, 0) or
  (nx, ny)) has no diagonal quad next to it. With nx and ny even (both thesis cases)
  all four corners are black and (0, ny), (nx, 0) are on no tow. These nodes belong
  to the membrane only; they are listed in the physical group ``nodes_without_tow``
  and the tow mesh simply does not contain them.

Units: inch. The builder is a pure function of its parameters; gmsh runs on one rank.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field

import numpy as np

from .. import tags
from ..checks import in_open_interval, integer_ratio, positive
from ..exceptions import InputError

__all__ = [
    "MAX_CELLS",
    "CheckerboardMesh",
    "CheckerboardSpec",
    "checkerboard_arrays",
]

#: Largest number of quads a checkerboard may have (about 50× the thesis' finest mesh
#: refined four times); larger requests are treated as typos rather than run.
MAX_CELLS = 20_000_000


@dataclass(frozen=True, slots=True)
class CheckerboardSpec:
    """Parameters of a checkerboard preform.

    Attributes:
        length: specimen length L along the load axis x (in), > 0.
        width: specimen width W along y (in), > 0.
        cell: cell length hx along x (in), > 0; must divide ``length``.
        fiber_angle: initial half fiber angle θ0 (degrees) between a tow and the x axis,
            in (0, 90); the cell height ``hx · tan θ0`` must divide ``width``.
    """

    length: float  # in
    width: float  # in
    cell: float  # in
    fiber_angle: float = 45.0  # degrees
    nx: int = field(init=False)
    ny: int = field(init=False)

    def __post_init__(self):
        length = positive("length", self.length, "in")
        width = positive("width", self.width, "in")
        cell = positive("cell", self.cell, "in")
        theta = in_open_interval("fiber_angle", self.fiber_angle, 0.0, 90.0, "deg")
        nx = integer_ratio("cell", length, cell, "length")
        hy = cell * math.tan(math.radians(theta))
        ny = integer_ratio("cell", width, hy, "width", "cell heights hx·tan(fiber_angle)")
        if nx * ny > MAX_CELLS:
            raise InputError("cell", f"{nx} × {ny} cells: at most {MAX_CELLS} cells allowed")
        for name, value in (
            ("length", length),
            ("width", width),
            ("cell", cell),
            ("fiber_angle", theta),
            ("nx", nx),
            ("ny", ny),
        ):
            object.__setattr__(self, name, value)

    @classmethod
    def from_tow_spacing(
        cls, length: float, width: float, tow_spacing: float, fiber_angle: float = 45.0
    ) -> CheckerboardSpec:
        """Spec from the perpendicular spacing s of parallel tows: hx = s / (2 sin θ0).

        A spacing whose cell does not fit the blank is reported under ``tow_spacing``,
        with the nearest spacings that fit (the cell's own check would name ``cell``,
        a key the caller did not give)."""
        s = positive("tow_spacing", tow_spacing, "in")
        theta = in_open_interval("fiber_angle", fiber_angle, 0.0, 90.0, "deg")
        sin = 2.0 * math.sin(math.radians(theta))
        try:
            return cls(length, width, s / sin, theta)
        except InputError as e:
            if e.field != "cell":
                raise
            fits = []  # the spacings of the cell counts next to this one that fit
            n = positive("length", length, "in") / (s / sin)
            for k in sorted({max(1, math.floor(n)), max(1, math.ceil(n))}):
                with contextlib.suppress(InputError):
                    fits.append(f"{cls(length, width, length / k, theta).tow_spacing:.6g}")
            hint = f": e.g. {' or '.join(fits)} in" if fits else ""
            raise InputError(
                "tow_spacing",
                f"{s:g} in gives cells of {s / sin:.6g} in, and {e.message}; the spacing "
                f"must be 2 sin(fiber_angle) · length / n for a whole n whose cells also "
                f"divide the width{hint}",
            ) from None

    @property
    def hx(self) -> float:
        """Cell length along x (in), exactly L / nx."""
        return self.length / self.nx

    @property
    def hy(self) -> float:
        """Cell height along y (in), exactly W / ny."""
        return self.width / self.ny

    @property
    def tow_spacing(self) -> float:
        """Perpendicular spacing of parallel tows (in): 2 hx sin θ0."""
        return 2.0 * self.hx * math.sin(math.radians(self.fiber_angle))

    @property
    def num_quads(self) -> int:
        return self.nx * self.ny


@dataclass(frozen=True)
class CheckerboardMesh:
    """Arrays of a checkerboard preform, 0-based node indices.

    Attributes:
        spec: the parameters.
        nodes: (N, 3) coordinates (in); node (i, j) has index ``j (nx + 1) + i``.
        quads: (nq, 4) corner nodes, counter-clockwise from the lower left (gmsh order).
        quad_kind: (nq,) ``tags.CROSSING_SHELL`` or ``tags.PLAIN_SHELL``.
        tows: (nt, 2) truss end nodes, ordered along +x.
        tow_family: (nt,) ``tags.TOW_PLUS`` or ``tags.TOW_MINUS``.
        tow_id: (nt,) which tow a segment belongs to: ``j − i`` for + tows, ``i + j`` for
            − tows (parity tells the family apart: even for +, odd for −).
        edges: boundary edges (ne, 2) per edge tag (clamps and free edges).
        nodes_without_tow: indices of the nodes that lie on no tow (corners).
    """

    spec: CheckerboardSpec
    nodes: np.ndarray
    quads: np.ndarray
    quad_kind: np.ndarray
    tows: np.ndarray
    tow_family: np.ndarray
    tow_id: np.ndarray
    edges: dict[int, np.ndarray]
    nodes_without_tow: np.ndarray


def checkerboard_arrays(spec: CheckerboardSpec) -> CheckerboardMesh:
    """Nodes, quads, tows and boundary edges of a checkerboard (pure numpy, no gmsh)."""
    nx, ny = spec.nx, spec.ny
    i = np.arange(nx + 1)
    j = np.arange(ny + 1)
    ii, jj = np.meshgrid(i, j)  # (ny+1, nx+1), row j
    nodes = np.zeros(((nx + 1) * (ny + 1), 3))
    # L * i / nx rather than i * hx: the far edges land exactly on x = L, y = W.
    nodes[:, 0] = (spec.length * ii / nx).ravel()
    nodes[:, 1] = (spec.width * jj / ny).ravel()

    def nid(a, b):
        return b * (nx + 1) + a

    qi, qj = np.meshgrid(np.arange(nx), np.arange(ny))
    qi, qj = qi.ravel(), qj.ravel()
    quads = np.stack(
        [nid(qi, qj), nid(qi + 1, qj), nid(qi + 1, qj + 1), nid(qi, qj + 1)], axis=1
    ).astype(np.int64)
    crossing = (qi + qj) % 2 == 0
    quad_kind = np.where(crossing, tags.CROSSING_SHELL, tags.PLAIN_SHELL).astype(np.int32)

    ci, cj = qi[crossing], qj[crossing]
    plus = np.stack([nid(ci, cj), nid(ci + 1, cj + 1)], axis=1)
    minus = np.stack([nid(ci, cj + 1), nid(ci + 1, cj)], axis=1)
    tows = np.concatenate([plus, minus]).astype(np.int64)
    tow_family = np.concatenate(
        [np.full(len(plus), tags.TOW_PLUS), np.full(len(minus), tags.TOW_MINUS)]
    ).astype(np.int32)
    tow_id = np.concatenate([cj - ci, ci + cj + 1]).astype(np.int64)

    edges = {
        tags.CLAMP_LEFT: np.stack([nid(0, j[:-1]), nid(0, j[1:])], axis=1),
        tags.CLAMP_RIGHT: np.stack([nid(nx, j[:-1]), nid(nx, j[1:])], axis=1),
        tags.FREE_BOTTOM: np.stack([nid(i[:-1], 0), nid(i[1:], 0)], axis=1),
        tags.FREE_TOP: np.stack([nid(i[:-1], ny), nid(i[1:], ny)], axis=1),
    }
    edges = {k: v.astype(np.int64) for k, v in edges.items()}

    on_tow = np.zeros(len(nodes), dtype=bool)
    on_tow[tows.ravel()] = True
    return CheckerboardMesh(
        spec=spec,
        nodes=nodes,
        quads=quads,
        quad_kind=quad_kind,
        tows=tows,
        tow_family=tow_family,
        tow_id=tow_id,
        edges=edges,
        nodes_without_tow=np.flatnonzero(~on_tow).astype(np.int64),
    )
