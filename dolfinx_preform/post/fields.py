"""Field output for ParaView: VTX (ADIOS2 ``.bp``) or XDMF, one file per element family.

``displacement.bp`` holds the P1 membrane displacement (in); ``cells.bp`` the DG0 cell
fields (fiber angle in deg, stage, shear strain, sliding in in, zone). The time value of
each record is the load level (elongation, fraction of L). Units: inch, degrees.
"""

from __future__ import annotations

from pathlib import Path

from .. import compat  # noqa: F401

import dolfinx.io as dio  # isort: skip

__all__ = ["FieldWriter"]


class FieldWriter:
    """Context manager writing P1 and DG0 fields at chosen load levels."""

    def __init__(self, comm, out_dir: Path, point_fields, cell_fields, fmt: str = "vtx"):
        self.fmt = fmt
        self.point_fields = list(point_fields)
        self.cell_fields = list(cell_fields)
        out_dir = Path(out_dir)
        mesh = self.point_fields[0].function_space.mesh
        if fmt == "vtx":
            self._writers = [
                dio.VTXWriter(comm, out_dir / "displacement.bp", self.point_fields, engine="BP4"),
                dio.VTXWriter(comm, out_dir / "cells.bp", self.cell_fields, engine="BP4"),
            ]
        else:
            self._xdmf = dio.XDMFFile(comm, out_dir / "fields.xdmf", "w")
            self._xdmf.write_mesh(mesh)
            self._writers = []

    def write(self, t: float):
        if self.fmt == "vtx":
            for w in self._writers:
                w.write(float(t))
        else:
            for f in self.point_fields + self.cell_fields:
                self._xdmf.write_function(f, float(t))

    def close(self):
        for w in self._writers:
            w.close()
        if self.fmt != "vtx":
            self._xdmf.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
