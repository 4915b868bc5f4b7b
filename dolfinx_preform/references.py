"""Explicit reference histories of reduced bias-extension cases, and the comparison of an
implicit run with them (issue 5).

Regenerate every reference file in ``tests/reference/`` with ONE command (serially; the
explicit solver gives the same history under ``mpiexec -n 2`` to 1e-8, the force to 1e-6)::

    .venv/bin/python -m dolfinx_preform.references            # all of them
    .venv/bin/python -m dolfinx_preform.references --only bias_extension_cell_2_3

The same command also makes the shallow-drape reference (``drape_cell_1_2.csv`` and
``drape_cell_1_2_shape.csv``; :mod:`.references_drape`).

Each file is a CSV of the explicit history (``EXPLICIT_HISTORY_COLUMNS``: the implicit
columns plus time and the energies) after ``#`` header lines that carry its provenance:
the command, the package version, the date, the case (its ``--set`` overrides and the
resolved ``[explicit]`` section), the outcome, and one ``# provenance: {...}`` line with
the same as JSON (:func:`read_reference` returns it).

Two references run the thesis formulation (``model.formulation = "thesis"``) to its
kinematic limit: requested to 30 %, it stops where a quad turns non-convex, at 24.7 % on
the cell-2/3 specimen and 21.2 % on cell 1/3 (the thesis mesh, cell 1/6, stops at
19.3 %). The implicit run of the same case stops within 0.1 % of elongation of it; the
comparison is over the common range, and the implicit run uses its default load steps
(:data:`IMPLICIT_STEPS`). The third, ``bias_extension_sliding_cell_2_3``, runs the
sliding tows (``model.formulation = "sliding"``, :mod:`.solver.explicit_sliding`) to 26 %
(status ``completed``: every quad stays convex), past the issue's 25 %; its settings and
their convergence study: :data:`SLIDING_SETTINGS`.

The explicit settings (loading time twice the quasi-static estimate, selective tow mass at
half the default target step) come from the convergence study
``benchmarks/explicit_convergence.py`` (results in
``benchmarks/results/explicit_convergence.json``, cell 2/3): against them the explicit
force curve changes by at most 0.43 % (relative L2) and the centre angle by at most 0.05°
when the loading time is halved to quadrupled or the step halved again, and by 0.11 % and
0.014° with the physical lumped mass (no selective mass, 2.5e5 steps): a seventh of the
tests' 3 % and a tenth of their 0.5°.

Units: inch, lbf, s, psi; angles in degrees; elongation as a fraction of L; energies
lbf·in.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import io
import json
import math
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__

__all__ = [
    "ANGLE_TOLERANCE",
    "FORCE_TOLERANCE",
    "IMPLICIT_STEPS",
    "REFERENCES",
    "REFERENCE_DIR",
    "Comparison",
    "ReferenceCase",
    "compare",
    "main",
    "read_reference",
    "reference_path",
]

#: tests/reference/ of the source tree (where the files are kept).
REFERENCE_DIR = Path(__file__).resolve().parents[1] / "tests" / "reference"

#: The issue's tolerances: relative L2 of the force over the common range, and the largest
#: difference of the centre half angle (deg).
FORCE_TOLERANCE = 0.03
ANGLE_TOLERANCE = 0.5

#: Load-step overrides of the implicit run compared with a reference: none, the defaults
#: (``loading.max_step = 0.02``). With ``solver.stage_rule = "path"`` the steps carry no
#: stage-switch error: measured against the references 0.41 % / 0.02° (cell 2/3) and
#: 0.32 % / 0.01° (cell 1/3); 0.07 % and 0.19 % in force with steps of 0.005. The former "step"
#: rule needed 0.005 steps: at the default steps it was 1.6 % / 0.36° and 2.3 % / 0.62°
#: off, a first-order load-step error past jamming.
IMPLICIT_STEPS: dict[str, object] = {}

#: The command that regenerates the files (written into their headers).
COMMAND = "python -m dolfinx_preform.references"


@dataclass(frozen=True)
class ReferenceCase:
    """One reference: the case's ``--set`` overrides and the explicit settings."""

    name: str
    description: str
    case: dict[str, object]  # --set overrides of the bias-extension case
    explicit: dict[str, object] = field(default_factory=dict)  # [explicit] overrides
    #: --set overrides of the implicit run compared with it (its load steps)
    implicit: dict[str, object] = field(default_factory=lambda: dict(IMPLICIT_STEPS))
    #: how the explicit run must end: "limit" (the thesis formulation's kinematic limit)
    #: or "completed" (the sliding tows reach loading.max_elongation)
    status: str = "limit"

    def overrides(self, explicit: bool) -> list[str]:
        """The case's overrides; with ``explicit``, the explicit run's settings too."""
        sets = [f"{k}={v}" for k, v in self.case.items()]
        if explicit:
            sets += [
                "solver.method=explicit",
                *(f"explicit.{k}={v}" for k, v in self.explicit.items()),
            ]
        return sets

    def implicit_overrides(self) -> list[str]:
        """The overrides of the implicit run compared with the reference."""
        return [*self.overrides(False), *(f"{k}={v}" for k, v in self.implicit.items())]

    def load(self, explicit: bool):
        """The explicit run's case, or (``explicit=False``) the implicit run's."""
        from .config import load_case

        sets = self.overrides(True) if explicit else self.implicit_overrides()
        return load_case("bias-extension", overrides=sets)


def _settings(loading_time: float, target_step: float) -> dict[str, object]:
    return {"loading_time": loading_time, "target_step": target_step, "row_interval": 0.0025}


#: The sliding reference (solver/explicit_sliding.py): loading time 3 s (twice the thesis
#: formulation's estimate at cell 2/3; K / W_int at most 2.2 %), the default target step
#: (0.7 · 0.9 of the tie's limit: 2.59e-5 s), the selective tow mass. Against it
#: (benchmarks/explicit_sliding_convergence.py, results in benchmarks/results/) the force
#: changes by at most 0.12 % (relative L2) and the angle by 0.024° when the loading time is
#: halved or doubled, the step halved, or the physical lumped mass used instead.
SLIDING_SETTINGS = {"loading_time": 3.0, "target_step": 0.0, "row_interval": 0.0025}

#: Loading times twice the quasi-static estimate (1.5 s · √((2/3) / cell): 3 s at 2/3,
#: 4.243 s at 1/3) and target steps half the default (half the membrane's stable step:
#: 2.100e-4 s at 2/3, 1.475e-4 s at 1/3, halved): see the module docstring.
REFERENCES: dict[str, ReferenceCase] = {
    r.name: r
    for r in (
        ReferenceCase(
            "bias_extension_cell_2_3",
            "bias extension 16 x 8 in, cell 2/3 in (288 shells + 288 trusses), thesis "
            "formulation, to its kinematic limit",
            {"mesh.cell": "2/3", "loading.max_elongation": 0.30, "solver.stage_rule": "path"},
            _settings(3.0, 1.05e-4),
        ),
        ReferenceCase(
            "bias_extension_cell_1_3",
            "bias extension 16 x 8 in, cell 1/3 in (1152 shells + 1152 trusses), thesis "
            "formulation, to its kinematic limit",
            {"mesh.cell": "1/3", "loading.max_elongation": 0.30, "solver.stage_rule": "path"},
            _settings(4.243, 7.4e-5),
        ),
        ReferenceCase(
            "bias_extension_sliding_cell_2_3",
            "bias extension 16 x 8 in, cell 2/3 in (288 shells + 288 trusses), sliding "
            "tows, to 26 % elongation",
            {
                "mesh.cell": "2/3",
                "loading.max_elongation": 0.26,
                "solver.stage_rule": "path",
                "model.formulation": "sliding",
            },
            SLIDING_SETTINGS,
            status="completed",
        ),
    )
}


def reference_path(name: str, directory: Path | None = None) -> Path:
    return (directory or REFERENCE_DIR) / f"{name}.csv"


# --- comparison -----------------------------------------------------------------------


@dataclass(frozen=True)
class Comparison:
    """An implicit history against a reference over their common elongation range.

    ``force_rel_l2`` = ‖F − F_ref‖ / ‖F_ref‖ in L2 over [0, common_end] (trapezoid on the
    run's elongations, the reference interpolated linearly there; F = 0 at 0 for both),
    ``angle_max_diff`` the largest |θ − θ_ref| (deg) at those points.
    """

    common_end: float
    force_rel_l2: float
    angle_max_diff: float
    points: int

    def passes(self, force_tol: float = FORCE_TOLERANCE, angle_tol: float = ANGLE_TOLERANCE):
        return self.force_rel_l2 <= force_tol and self.angle_max_diff <= angle_tol

    def as_dict(self) -> dict:
        return {
            "common_end": self.common_end,
            "force_rel_l2": self.force_rel_l2,
            "angle_max_diff_deg": self.angle_max_diff,
            "points": self.points,
        }


def _columns(history) -> dict[str, np.ndarray]:
    if isinstance(history, dict):
        return {k: np.asarray(v, dtype=float) for k, v in history.items()}
    keys = ("elongation", "force", "center_half_angle")
    return {k: np.array([r[k] for r in history], dtype=float) for k in keys}


def compare(run, reference, initial_half_angle: float = 45.0) -> Comparison:
    """Compare ``run`` with ``reference``: each a list of history rows or a dict of
    columns with ``elongation``, ``force`` (lbf) and ``center_half_angle`` (deg); the
    reference should be the densely sampled one (it is interpolated)."""
    a, r = _columns(run), _columns(reference)
    end = float(min(a["elongation"].max(), r["elongation"].max()))
    sel = a["elongation"] <= end * (1.0 + 1e-12)
    e = np.concatenate([[0.0], a["elongation"][sel]])
    f = np.concatenate([[0.0], a["force"][sel]])
    th = np.concatenate([[initial_half_angle], a["center_half_angle"][sel]])
    re = np.concatenate([[0.0], r["elongation"]])
    f_ref = np.interp(e, re, np.concatenate([[0.0], r["force"]]))
    th_ref = np.interp(e, re, np.concatenate([[initial_half_angle], r["center_half_angle"]]))
    num = np.trapezoid((f - f_ref) ** 2, e)
    den = np.trapezoid(f_ref**2, e)
    l2 = math.sqrt(num / den) if den > 0 else math.inf
    return Comparison(end, l2, float(np.abs(th - th_ref).max()), int(sel.sum()))


# --- files ----------------------------------------------------------------------------


def read_reference(path) -> tuple[dict[str, np.ndarray], dict]:
    """A reference file: (columns as arrays, provenance dict)."""
    text = Path(path).read_text(encoding="utf-8")
    prov: dict = {}
    body = []
    for line in text.splitlines():
        if line.startswith("# provenance: "):
            prov = json.loads(line[len("# provenance: ") :])
        elif not line.startswith("#"):
            body.append(line)
    data = np.genfromtxt(io.StringIO("\n".join(body)), delimiter=",", names=True)
    cols = {name: np.atleast_1d(data[name]).astype(float) for name in data.dtype.names}
    return cols, prov


def _header(ref: ReferenceCase, case, out, argv: list[str]) -> list[str]:
    from .config import case_to_dict

    q = out.max_kinetic_ratio
    prov = {
        "name": ref.name,
        "description": ref.description,
        "command": " ".join([COMMAND, *map(shlex.quote, argv)]),
        "package_version": __version__,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "case_overrides": ref.overrides(explicit=False),
        "explicit": case_to_dict(case)["explicit"],
        "status": out.status,
        "reason": out.reason,
        "final_elongation": out.final_elongation,
        "time_steps": out.steps,
        "time_step_s": out.dt,
        "min_time_step_s": out.min_dt,
        "loading_time_s": out.loading_time,
        "max_kinetic_ratio": q,
        "max_energy_balance_error": out.max_balance_error,
        "wall_time_s": out.wall_time,
    }
    return [
        f"# dolfinx_preform explicit reference {ref.name}: {ref.description}",
        f"# command: {prov['command']}  (regenerates every file in tests/reference/)",
        f"# package version: {__version__}; date: {prov['date']}; serial",
        f"# case: bias-extension {' '.join('--set ' + s for s in prov['case_overrides'])}",
        f"# explicit: {json.dumps(prov['explicit'])}",
        f"# outcome: {out.status}: {out.reason}; {out.steps} time steps of {out.dt:.4g} s "
        f"(smallest {out.min_dt:.4g} s) over {out.loading_time:g} s; largest kinetic / internal "
        f"energy after 10 % of the loading time {q:.3g}",
        "# units: elongation fraction of L, displacement in, force lbf, angles deg, time s, "
        "energies lbf·in",
        "# provenance: " + json.dumps(prov),
    ]


def generate(ref: ReferenceCase, directory: Path, argv: list[str], comm=None) -> Path:
    """Run the explicit reference ``ref`` and write its file (rank 0). Collective."""
    from mpi4py import MPI

    from .cases.bias_extension_explicit import EXPLICIT_HISTORY_COLUMNS
    from .cases.explicit_run import explicit_case
    from .results import _cell, _csv_line

    comm = comm or MPI.COMM_WORLD
    case = ref.load(explicit=True)
    out = explicit_case(case, comm).run()
    if out.status != ref.status or not out.quasi_static:
        raise RuntimeError(
            f"{ref.name}: {out.status}: {out.reason} (K/W {out.max_kinetic_ratio:.3g})"
        )
    path = reference_path(ref.name, directory)
    if comm.rank == 0:
        lines = [ln.encode() + b"\n" for ln in _header(ref, case, out, argv)]
        lines.append(_csv_line(EXPLICIT_HISTORY_COLUMNS))
        for row in out.history:
            lines.append(_csv_line([_cell(c, row[c]) for c in EXPLICIT_HISTORY_COLUMNS]))
        directory.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"".join(lines))
    return path


def main(argv: list[str] | None = None) -> int:
    with contextlib.suppress(ImportError):  # the PyPI wheel's MPI preload; not on Debian
        import dolfinx_solver  # noqa: F401  (before dolfinx / petsc4py)

    from .references_drape import DRAPE_REFERENCES, generate_drape

    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(prog=COMMAND, description=__doc__.split("\n\n")[0])
    names = sorted([*REFERENCES, *DRAPE_REFERENCES])
    p.add_argument("--only", choices=names, action="append", help="one reference")
    p.add_argument("--out-dir", type=Path, default=REFERENCE_DIR, help="default tests/reference")
    args = p.parse_args(argv)
    for name in args.only or [*REFERENCES, *DRAPE_REFERENCES]:
        if name in DRAPE_REFERENCES:  # the shallow drape (references_drape.py)
            path = generate_drape(DRAPE_REFERENCES[name], args.out_dir, argv, COMMAND)
        else:
            path = generate(REFERENCES[name], args.out_dir, argv)
        print(f"wrote {path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
