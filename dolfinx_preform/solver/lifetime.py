"""The end of a run: its parallel PETSc objects destroyed, on every rank at one point.

petsc4py destroys a dropped PETSc object on one rank at once, but a parallel one it only
*parks*, on its communicator's garbage list, until a collective ``PETSc.garbage_cleanup``
on that communicator, which nothing calls. A parked vector of a DOLFINx function also keeps
that function's index map and mesh, and so their MPI communicators, alive. Measured at
two ranks (MPICH's 2048 communicators a process): each bias run of a study in one process
(cell 1/2 in, to 5 %) left 6 communicators taken and each drape (cell 1/2 in, to 0.3 in)
4, so a study or a calibration of about 340 such runs would stop with "Too many
communicators"; with :func:`release_run` at the end of each run none is left
(``tests/unit/test_lifetime.py``, at two ranks; on one rank there is nothing to leak).

:func:`release_run` takes the run's objects (the case run, and an explicit integrator
next to it), and:

1. destroys their Newton solvers (``newton.destroy()``: SNES, KSP, the factorisation);
2. finds every live parallel PETSc object reachable from them through attributes and
   containers of this package's and DOLFINx's Python objects (not through functions,
   modules, numpy arrays or other libraries' objects, so nothing the caller holds);
3. empties the garbage of their communicators (the run's temporaries parked there);
4. destroys them.

The collective steps go in the order of PETSc's object ids: each rank counts its own
(objects on one rank included, so the numbers may differ between ranks), but the
objects created collectively keep the same order on every rank. The ranks first check
that they found the same objects in that order (type and global size of each), and on
a mismatch leave them to the garbage collector with a warning (a leak, never a hang).
After it the run's PETSc objects are gone: read its results first. Collective.
"""

from __future__ import annotations

import gc
import logging

from mpi4py import MPI
from petsc4py import PETSc

__all__ = ["reachable_petsc_objects", "release_run"]

log = logging.getLogger(__name__)

_CONTAINERS = (list, tuple, dict, set, frozenset)
_PACKAGES = ("dolfinx_preform.", "dolfinx.")


def _followed(obj) -> bool:
    """Whether the search looks inside ``obj``: containers and the instances of classes
    defined in this package or in DOLFINx's Python layer."""
    if isinstance(obj, _CONTAINERS):
        return True
    if isinstance(obj, type):
        return False
    module = type(obj).__module__ or ""
    return module.startswith(_PACKAGES) or module in ("dolfinx_preform", "dolfinx")


def reachable_petsc_objects(*roots) -> list[PETSc.Object]:
    """The live PETSc objects on more than one rank reachable from ``roots`` (see the
    module's docstring), each once, in the order of their PETSc object ids. Local."""
    found: dict[int, PETSc.Object] = {}
    seen: set[int] = set()
    stack = list(roots)
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, PETSc.Object):
            if obj.handle and obj.getComm().getSize() > 1:
                found[id(obj)] = obj
            continue
        if _followed(obj):
            stack.extend(gc.get_referents(obj))
    return sorted(found.values(), key=lambda o: o.getId())


def _signature(o: PETSc.Object) -> tuple:
    """What every rank finds the same for a collectively created object: its type and,
    for a vector or a matrix, its global size."""
    if isinstance(o, PETSc.Vec | PETSc.Mat):
        return (type(o).__name__, o.getSize())
    return (type(o).__name__,)


def release_run(*roots, comm: MPI.Comm) -> int:
    """Destroy what the finished run ``roots`` hold of PETSc (see the module's docstring).
    Returns the number of parallel objects destroyed (0 on one rank, where petsc4py
    destroys dropped objects itself). Collective on ``comm``."""
    for root in roots:
        newton = getattr(root, "newton", None)
        if newton is not None:
            newton.destroy()
    if comm.size == 1:
        return 0
    gc.collect()  # the run's reference cycles: their PETSc objects parked now, cleaned below
    objects = reachable_petsc_objects(*roots)
    mine = [_signature(o) for o in objects]
    if any(other != mine for other in comm.allgather(mine)):
        log.warning(
            "the ranks hold different PETSc objects at the end of the run: left to the "
            "garbage collector (a study of many runs in one process may run out of MPI "
            "communicators)"
        )
        return 0
    comms: list[PETSc.Comm] = []
    for o in objects:
        c = o.getComm()
        if not any(c.tompi4py().Compare(d.tompi4py()) == MPI.IDENT for d in comms):
            comms.append(c)
    for c in comms:
        PETSc.garbage_cleanup(c)
    for o in objects:
        o.destroy()
    return len(objects)
