"""Preform geometry: gmsh builders of unit-cell meshes and the jamming-angle model."""

from .checkerboard import CheckerboardMesh, CheckerboardSpec, checkerboard_arrays
from .gmsh_model import checkerboard_model, gmsh_session, write_checkerboard_msh, write_msh
from .jamming import JammingAngle, box_strains, jamming_angle

__all__ = [
    "CheckerboardMesh",
    "CheckerboardSpec",
    "JammingAngle",
    "box_strains",
    "checkerboard_arrays",
    "checkerboard_model",
    "gmsh_session",
    "jamming_angle",
    "write_checkerboard_msh",
    "write_msh",
]
