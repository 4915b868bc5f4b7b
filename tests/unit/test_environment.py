"""The set-up gives what the product needs: DOLFINx 0.11 (or Debian's 0.9), MPI, offscreen
rendering."""

import os
import subprocess
import sys

import dolfinx
import pytest

from dolfinx_preform import compat

from ..conftest import serial_only


def test_dolfinx_version():
    assert compat.DOLFINX_VERSION >= (0, 9)
    assert dolfinx.has_petsc


def _vtk_has_egl() -> bool:
    import vtkmodules.vtkRenderingOpenGL2 as gl

    return hasattr(gl, "vtkEGLRenderWindow")


@serial_only()
@pytest.mark.skipif(
    compat.DOLFINX_VERSION < (0, 10) and not _vtk_has_egl(),
    reason="Debian's VTK (python3-vtk9) is built for X11 only, without an EGL render "
    "window; the package plots with matplotlib and does not need it",
)
def test_offscreen_render_through_egl(tmp_path):
    """pyvista renders without a display (the EGL libraries scripts/setup.sh installs)."""
    script = (
        "import pyvista as pv\n"
        "p = pv.Plotter(off_screen=True, window_size=(200, 150))\n"
        "p.add_mesh(pv.Sphere(), color='red')\n"
        f"img = p.screenshot({str(tmp_path / 's.png')!r}, return_img=True)\n"
        "print(img.shape, int(img.std() > 0))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    r = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120
    )
    if r.returncode != 0:
        pytest.fail(f"offscreen rendering failed:\n{r.stderr[-2000:]}")
    assert r.stdout.split()[-1] == "1"  # the picture is not blank
    assert (tmp_path / "s.png").stat().st_size > 1000
