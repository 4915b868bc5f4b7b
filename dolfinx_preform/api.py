"""The Python API: build a case, run it, read its results; studies and calibration.

Units: inch, lbf, s, psi; angles in degrees; elongations as fractions of the specimen
length. Import ``dolfinx_solver`` (or anything that loads DOLFINx) before running a case.

Cases::

    from dolfinx_preform import api

    case = api.build_case("bias-extension", {"mesh.cell": "1/3", "medium.E1": 12.0})
    case = api.case_from_file("demos/bias_extension.toml", {"loading.max_elongation": 0.15})
    run = api.run(case, "runs/e1-12")          # a Run: the run directory, read back
    run.status, run.summary["final_force"]     # "completed" | "limit" | "failed"
    h = run.history                            # column -> numpy array (history.csv)
    h["elongation"], h["force"], h["center_half_angle"]
    run.records                                # the same, one dict per converged step
    run.fields                                 # {"displacement": Path(".../displacement.bp"), ...}
    run.final_displacement                     # (N, 3) numpy array at the last converged step
    api.Run.load("runs/e1-12")                 # a finished (or stopped) run from its directory

Settings are dotted keys of the case (``show-config`` lists them) with Python values; a
string that is a fraction (``"1/6"``) is a number, as on the command line. Studies
(:class:`~dolfinx_preform.study.Study`) sweep settings over a case, calibration
(:func:`~dolfinx_preform.calibration.calibrate`) fits them to a measured curve; both are
re-exported here.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import InputError

__all__ = [
    "Run",
    "Study",
    "build_case",
    "calibrate",
    "case_from_file",
    "read_curve",
    "run",
    "setting",
]

_FRACTION = re.compile(r"\s*[+-]?\d+\s*/\s*\d+\s*")


def setting(key: str, value: object) -> str:
    """One ``KEY=VALUE`` override from a dotted key and a Python value.

    ``setting("medium.E1", 12.0) == "medium.E1=12.0"``; a fraction string stays a number
    (``setting("mesh.cell", "1/3") == "mesh.cell=1/3"``); other strings are quoted.
    """
    from .config import _toml_value

    if not isinstance(key, str) or not key:
        raise InputError("setting", f"{key!r} must be a dotted key such as medium.E1")
    if isinstance(value, str) and _FRACTION.fullmatch(value):
        return f"{key}={value.strip()}"
    value = _python(value)
    try:
        return f"{key}={_toml_value(value)}"
    except TypeError:
        raise InputError(
            key,
            f"{value!r} ({type(value).__name__}) must be a number, a string, a boolean "
            "or a list of them",
        ) from None


def _python(value: object) -> object:
    """numpy scalars and arrays (also inside lists) as Python values."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple):
        return [_python(v) for v in value]
    return value


def _overrides(settings: Mapping[str, object] | Sequence[str] | None) -> list[str]:
    if settings is None:
        return []
    if isinstance(settings, Mapping):
        return [setting(k, v) for k, v in settings.items()]
    if isinstance(settings, str):
        return [settings]
    return [str(s) for s in settings]


def build_case(
    name: str = "bias-extension",
    settings: Mapping[str, object] | Sequence[str] | None = None,
    *,
    config: str | os.PathLike | None = None,
):
    """The validated case ``name``: its shipped case file (``demos/``), then the TOML file
    ``config``, then ``settings`` (dotted key -> value, or ``KEY=VALUE`` strings).

    Raises :class:`~dolfinx_preform.exceptions.InputError` naming the field.
    """
    from .cases.registry import resolve_case

    return resolve_case(name, config=config, overrides=_overrides(settings))


def case_from_file(
    path: str | os.PathLike, settings: Mapping[str, object] | Sequence[str] | None = None
):
    """The case in the TOML file ``path`` (its ``case`` key names it; default
    bias-extension), with ``settings`` applied on top."""
    from .config import read_toml

    name = read_toml(path).get("case", "bias-extension")
    if not isinstance(name, str):
        raise InputError(f"{os.fspath(path)}: case", f"{name!r} must be a case name (a string)")
    return build_case(name, settings, config=path)


def run(case, out: str | os.PathLike, comm=None, *, restart: bool = False, progress=False):
    """Run the validated ``case`` into the directory ``out`` (new or empty) and return
    the :class:`Run` read back from it. ``progress``: draw a progress bar (on a terminal,
    rank 0). Collective under MPI (``comm`` default ``COMM_WORLD``)."""
    from .cases.registry import run_function
    from .progress import Progress, progress_wanted

    if comm is None:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    runner = run_function(case)
    with Progress(progress_wanted(not progress, comm)) as bar:
        loading = case.loading  # the drape's load is the punch travel (in)
        end = getattr(loading, "max_elongation", None) or loading.max_penetration
        on_step = bar.run_task(case.case, end)
        _, run_dir = runner(case, out, comm, restart=restart, on_step=on_step)
    comm.barrier()
    return Run(run_dir)


class Run:
    """A run directory, read back: summary, case, history, fields, final state, and a
    drape's shear profiles.

    Everything is read lazily from the files (``summary.json``, ``case.toml``,
    ``history.csv``, ``fields/``, ``final_state.npz``, ``shear_profile.csv``); a run
    that was killed has no ``summary.json`` (``status`` is then ``"interrupted"``).
    """

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        if not (self.directory / "history.csv").is_file():
            raise InputError(
                "run_dir", f"{self.directory} has no history.csv: must be a run directory"
            )

    @classmethod
    def load(cls, directory: str | os.PathLike) -> Run:
        return cls(directory)

    def __repr__(self) -> str:
        return f"Run({os.fspath(self.directory)!r}, status={self.status!r})"

    @cached_property
    def summary(self) -> dict[str, Any]:
        """``summary.json`` as a dict ({} for a run without one)."""
        p = self.directory / "summary.json"
        return json.loads(p.read_text()) if p.is_file() else {}

    @property
    def status(self) -> str:
        """completed | limit | failed, or interrupted (no summary.json)."""
        return self.summary.get("status", "interrupted")

    @property
    def reason(self) -> str:
        return self.summary.get("reason", "the run stopped before writing summary.json")

    @cached_property
    def case(self):
        """The resolved case the run used (from ``case.toml``)."""
        from .config import load_case, read_toml

        p = self.directory / "case.toml"
        return load_case(read_toml(p)["case"], config=p)

    @property
    def history(self) -> dict[str, np.ndarray]:
        """``history.csv`` as column -> float array (one value per converged step)."""
        from .results import read_history

        return read_history(self.directory / "history.csv")

    @property
    def records(self) -> list[dict[str, float]]:
        """``history.csv`` as one dict per converged step."""
        h = self.history
        n = len(next(iter(h.values()))) if h else 0
        return [{k: v[i].item() for k, v in h.items()} for i in range(n)]

    @property
    def fields(self) -> dict[str, Path]:
        """The field files for ParaView by name (VTX ``.bp`` directories or XDMF)."""
        d = self.directory / "fields"
        names = {"displacement": "displacement.bp", "cells": "cells.bp", "xdmf": "fields.xdmf"}
        return {k: d / v for k, v in names.items() if (d / v).exists()}

    @cached_property
    def final_state(self) -> dict[str, np.ndarray]:
        """The last converged state (see :mod:`dolfinx_preform.post.final_state`)."""
        from .post.final_state import FINAL_STATE_FILE, read_final_state

        p = self.directory / FINAL_STATE_FILE
        if not p.is_file():
            raise InputError(
                "run_dir", f"{self.directory} has no {FINAL_STATE_FILE}: no converged step"
            )
        return read_final_state(p)

    @cached_property
    def shear_profiles(self) -> dict[float, dict[str, dict[str, np.ndarray]]]:
        """A drape run's shear on the punch against the pin-jointed net at each output
        level (``shear_profile.csv``, :mod:`dolfinx_preform.post.shear_profile`):
        penetration (in) -> set (``axis``, ``diagonal``, ``all``) -> the arrays ``x``,
        ``y``, ``r`` (undeformed, from the pole, in), ``shear`` and ``pin_jointed``
        (deg). InputError ``run_dir`` for a run without the file (a bias-extension run,
        a drape killed before its end)."""
        from .post.shear_profile import PROFILE_FILE, read_profiles

        p = self.directory / PROFILE_FILE
        if not p.is_file():
            raise InputError("run_dir", f"{self.directory} has no {PROFILE_FILE}")
        try:
            return read_profiles(p)
        except (OSError, ValueError, IndexError) as e:
            raise InputError("run_dir", f"{p}: cannot be read ({e})") from None

    @property
    def final_displacement(self) -> np.ndarray:
        """(N, 3) membrane node displacements at the last converged step, in; the nodes
        are ``final_state["nodes"]`` (reference coordinates, sorted by x, y, z)."""
        return self.final_state["displacement"]


from .calibration import calibrate, read_curve  # noqa: E402  (they use the above)
from .study import Study  # noqa: E402
