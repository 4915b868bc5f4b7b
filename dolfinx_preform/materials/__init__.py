"""Constitutive laws of the preform model.

``reference``: plain-numpy material-point transcription of the thesis' LS-DYNA ``umat41``
(transition medium, shell branch), the reference for the DOLFINx laws. Units: inch, lbf, s,
psi.
"""

from .reference import (
    STAGE1_POISSON_ASSUMED,
    DriveRecords,
    MaterialPoint,
    MaterialState,
    ParameterError,
    TransitionMediumParameters,
    box_log_strains,
    closed_form_stress,
    drive,
    plane_stress_stiffness,
    stage_of,
    trilinear_uniaxial,
    umat41_shell,
)

__all__ = [
    "STAGE1_POISSON_ASSUMED",
    "DriveRecords",
    "MaterialPoint",
    "MaterialState",
    "ParameterError",
    "TransitionMediumParameters",
    "box_log_strains",
    "closed_form_stress",
    "drive",
    "plane_stress_stiffness",
    "stage_of",
    "trilinear_uniaxial",
    "umat41_shell",
]
