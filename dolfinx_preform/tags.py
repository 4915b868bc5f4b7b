"""Tag constants shared by the gmsh builders, the mesh loader and the solver.

One place for every integer that names a part of a preform mesh.

gmsh entities and physical groups written by the checkerboard builder (``.msh``):

========  ====  ===================  =====================================================
dim       tag   physical group name  what
========  ====  ===================  =====================================================
2         1     ``shells``           quads carrying both diagonals as tows ("crossings")
2         2     ``shells``           quads carrying no tow
1         1     ``tows_plus``        +theta0 tow segments (2-node lines)
1         2     ``tows_minus``       -theta0 tow segments (2-node lines)
1         3     ``clamp_left``       membrane edges on x = 0 (clamped end)
1         4     ``clamp_right``      membrane edges on x = L (clamped end)
1         5     ``free_bottom``      membrane edges on y = 0 (free edge)
1         6     ``free_top``         membrane edges on y = W (free edge)
0         1     ``nodes_without_tow`` corner nodes that lie on no tow (2 per specimen)
========  ====  ===================  =====================================================

On the DOLFINx side the same integers become mesh tags: the membrane's cell tags are
``CROSSING_SHELL`` / ``PLAIN_SHELL``, its facet tags the four edge tags, the tow mesh's
cell tags ``TOW_PLUS`` / ``TOW_MINUS``.
"""

__all__ = [
    "CLAMP_LEFT",
    "CLAMP_RIGHT",
    "CROSSING_SHELL",
    "EDGE_NAMES",
    "FREE_BOTTOM",
    "FREE_TOP",
    "NODES_WITHOUT_TOW",
    "PLAIN_SHELL",
    "SHELL_GROUP",
    "TOW_MINUS",
    "TOW_NAMES",
    "TOW_PLUS",
]

CROSSING_SHELL = 1
PLAIN_SHELL = 2
SHELL_GROUP = "shells"

TOW_PLUS = 1
TOW_MINUS = 2
TOW_NAMES = {TOW_PLUS: "tows_plus", TOW_MINUS: "tows_minus"}

CLAMP_LEFT = 3
CLAMP_RIGHT = 4
FREE_BOTTOM = 5
FREE_TOP = 6
EDGE_NAMES = {
    CLAMP_LEFT: "clamp_left",
    CLAMP_RIGHT: "clamp_right",
    FREE_BOTTOM: "free_bottom",
    FREE_TOP: "free_top",
}

NODES_WITHOUT_TOW = 1
