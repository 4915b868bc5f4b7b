"""gmsh models of preforms: build one from arrays, write it as ``.msh``.

The model is made of *discrete* entities filled with the builder's own nodes and
elements, so the node numbering is ours (node (i, j) of a checkerboard is node tag
``j (nx + 1) + i + 1``) and a ``.msh`` written twice from the same parameters is the
same file byte for byte. Entity and physical-group tags are those of :mod:`..tags`.

gmsh runs on one rank only (``rank``, default 0); the other ranks get ``None``.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

from .. import tags
from .checkerboard import CheckerboardMesh, CheckerboardSpec, checkerboard_arrays

__all__ = ["checkerboard_model", "gmsh_session", "write_checkerboard_msh", "write_msh"]

_GMSH_QUAD = 3  # 4-node quadrangle
_GMSH_LINE = 1  # 2-node line
_GMSH_POINT = 15  # 1-node point


@contextlib.contextmanager
def gmsh_session():
    """Initialise gmsh quietly for the block (if it is not running already)."""
    import gmsh

    started = not gmsh.isInitialized()
    if started:
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        yield gmsh
    finally:
        if started:
            gmsh.finalize()


def _add_preform(gmsh, cb: CheckerboardMesh, name: str):
    gmsh.model.add(name)
    nq = len(cb.quads)
    node_tags = np.arange(1, len(cb.nodes) + 1, dtype=np.uint64)

    gmsh.model.addDiscreteEntity(2, tags.CROSSING_SHELL)
    gmsh.model.addDiscreteEntity(2, tags.PLAIN_SHELL)
    # Every node is classified on the first surface; elements of the other entities
    # reference nodes of entity (2, 1), which gmsh allows.
    gmsh.model.mesh.addNodes(2, tags.CROSSING_SHELL, node_tags, cb.nodes.ravel())

    elem_tag = 1

    def add(dim, ent, etype, conn):
        nonlocal elem_tag
        n = len(conn)
        if n == 0:
            return
        etags = np.arange(elem_tag, elem_tag + n, dtype=np.uint64)
        gmsh.model.mesh.addElementsByType(
            ent, etype, etags, (np.asarray(conn) + 1).astype(np.uint64).ravel()
        )
        elem_tag += n

    quad_ids = np.arange(nq)
    for kind in (tags.CROSSING_SHELL, tags.PLAIN_SHELL):
        add(2, kind, _GMSH_QUAD, cb.quads[quad_ids[cb.quad_kind == kind]])

    for family in (tags.TOW_PLUS, tags.TOW_MINUS):
        gmsh.model.addDiscreteEntity(1, family)
        add(1, family, _GMSH_LINE, cb.tows[cb.tow_family == family])
    for edge_tag, conn in sorted(cb.edges.items()):
        gmsh.model.addDiscreteEntity(1, edge_tag)
        add(1, edge_tag, _GMSH_LINE, conn)
    if len(cb.nodes_without_tow):
        gmsh.model.addDiscreteEntity(0, tags.NODES_WITHOUT_TOW)
        add(0, tags.NODES_WITHOUT_TOW, _GMSH_POINT, cb.nodes_without_tow[:, None])

    gmsh.model.addPhysicalGroup(
        2, [tags.CROSSING_SHELL, tags.PLAIN_SHELL], tags.CROSSING_SHELL, tags.SHELL_GROUP
    )
    for family, pname in tags.TOW_NAMES.items():
        gmsh.model.addPhysicalGroup(1, [family], family, pname)
    for edge_tag, pname in tags.EDGE_NAMES.items():
        gmsh.model.addPhysicalGroup(1, [edge_tag], edge_tag, pname)
    if len(cb.nodes_without_tow):
        gmsh.model.addPhysicalGroup(
            0, [tags.NODES_WITHOUT_TOW], tags.NODES_WITHOUT_TOW, "nodes_without_tow"
        )
    return gmsh.model


def checkerboard_model(spec: CheckerboardSpec, comm=None, rank: int = 0, name: str = "preform"):
    """Build the checkerboard of ``spec`` as the current gmsh model.

    Must be called inside :func:`gmsh_session` on ``rank``; returns ``gmsh.model`` there
    and ``None`` on every other rank of ``comm`` (gmsh is not touched there).
    """
    if comm is not None and comm.rank != rank:
        return None
    import gmsh

    return _add_preform(gmsh, checkerboard_arrays(spec), name)


def write_msh(model, path: str | os.PathLike) -> Path:
    """Write the current gmsh model as ASCII MSH 4.1, atomically (temp file + rename).

    A failed write leaves no file at ``path``.
    """
    import gmsh

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
    gmsh.option.setNumber("Mesh.Binary", 0)
    gmsh.option.setNumber("Mesh.SaveAll", 0)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".msh", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a mesh is a shareable file
        gmsh.write(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def write_checkerboard_msh(spec: CheckerboardSpec, path, comm=None, rank: int = 0):
    """Build the checkerboard of ``spec`` and write it to ``path`` (on ``rank`` only).

    Returns the :class:`CheckerboardMesh` arrays on ``rank`` and ``None`` elsewhere.
    """
    if comm is not None and comm.rank != rank:
        return None
    cb = checkerboard_arrays(spec)
    with gmsh_session() as gmsh:
        _add_preform(gmsh, cb, Path(path).stem)
        write_msh(gmsh.model, path)
        gmsh.model.remove()
    return cb
