"""dolfinx_preform: implicit FEniCSx stamping and draping of dry woven composite preforms.

Tows are 2-node 3D truss elements; the gaps between them are a fictitious membrane
("transition medium") whose history-dependent law carries inter-tow friction, fiber-angle
jamming and sliding. Units throughout: inch, lbf, s, psi; angles in degrees at interfaces.

Importing the package is cheap: DOLFINx is imported only by the modules that need it
(``mesh``, ``coupling``, ``post.fiber_angle``), so geometry and the command line's
argument checks work without touching MPI.

The Python API (:mod:`dolfinx_preform.api`) is re-exported here: ``build_case``,
``case_from_file``, ``run``, ``Run``, ``Study``, ``calibrate``, ``read_curve``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("dolfinx_preform")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

from .api import (
    Run,
    Study,
    build_case,
    calibrate,
    case_from_file,
    read_curve,
    run,
    setting,
)

__all__ = [
    "Run",
    "Study",
    "__version__",
    "build_case",
    "calibrate",
    "case_from_file",
    "read_curve",
    "run",
    "setting",
]
