"""Preform geometry: gmsh builders of unit-cell meshes (the checkerboard and the thesis'
earlier rack-edge pinned and tongue-and-groove cells) and the jamming-angle model."""

from .checkerboard import CheckerboardMesh, CheckerboardSpec, checkerboard_arrays
from .gmsh_model import checkerboard_model, gmsh_session, write_checkerboard_msh, write_msh
from .jamming import JammingAngle, box_strains, jamming_angle
from .unit_cells import (
    RackEdgeSpec,
    TongueGrooveSpec,
    UnitCellMesh,
    rack_edge_arrays,
    tongue_groove_arrays,
    unit_cell_model,
    write_unit_cell_msh,
)

__all__ = [
    "CheckerboardMesh",
    "CheckerboardSpec",
    "JammingAngle",
    "RackEdgeSpec",
    "TongueGrooveSpec",
    "UnitCellMesh",
    "box_strains",
    "checkerboard_arrays",
    "checkerboard_model",
    "gmsh_session",
    "jamming_angle",
    "rack_edge_arrays",
    "tongue_groove_arrays",
    "unit_cell_model",
    "write_checkerboard_msh",
    "write_msh",
    "write_unit_cell_msh",
]
