"""The explicit reference of a shallow drape, and the comparison of an implicit drape with
it (issue 5).

Made by ``python -m dolfinx_preform.references`` together with the bias-extension
references (:mod:`.references`; ``--only drape_cell_1_2`` for this one). Two files in
``tests/reference/``, each after ``#`` header lines with its provenance (command, package
version, date, the case's overrides, the resolved ``[explicit]`` section, the outcome;
one ``# provenance: {...}`` JSON line):

``NAME.csv``        the explicit history (:data:`.cases.drape_explicit.EXPLICIT_DRAPE_COLUMNS`:
                    the implicit drape's columns plus time, the mean punch force over each
                    row interval and the energies), a row every 0.005 in of punch travel;
``NAME_shape.csv``  the nodal shape at :attr:`DrapeReference.shape_levels`: penetration,
                    the node's reference position x, y and its displacement ux, uy, uz
                    (in), the nodes sorted by reference position (the key that does not
                    depend on the partition).

**What is compared.** The implicit drape is a dynamic run by design (backward-Euler inertia
of the preform's mass times ``loading.mass_scale``, the punch at ``loading.punch_speed``).
The explicit reference solves the same equations of motion (same mass, punch motion,
contact, symmetry, bending) with central differences, which do not dissipate. At the
case's defaults (mass scale 1, 1 in/s) the two differ through the dynamics itself: on the
reduced drape (cell 1/2 in to 0.2 in, no bending) the punch hits the resting blank at
1 in/s and the explicit blank bounces off it (punch force zero at most time steps,
kinetic energy 56 % of the punch work at 0.2 in), while backward Euler with its 0.02 s
steps (180 times the contact's period) damps the impact (kinetic 48 %, dissipated 14 % of
the work); that implicit punch force, 2.4e-4 lbf at 0.2 in, is three quarters inertia. The
implicit force is 48 % (relative L2) off the explicit one there: a difference of time
integrators on an impact, not a model error. With less mass both tend to the quasi-static
drape (``benchmarks/explicit_drape_convergence.py``, results in
``benchmarks/results/explicit_drape_convergence.json``).

**Why bending.** Without bending stiffness the free blank inside the holder opening (slack
tows, a membrane) has a nearly undetermined shape: it moved by 17 % of the penetration
when the implicit steps were halved and by 23 % when the explicit time step was halved,
and the two runs' shapes differed by 16-20 % (the issue allows 2 %). The thesis ran its
drape with LS-DYNA shells, whose bending stiffness is E t³ / 12 = 3.4e-6 lbf·in (stage 1);
with it (``medium.bending_stiffness``, :mod:`.materials.bending`, on both sides) the shape
is determined: the implicit shape moves by 0.06 % of the penetration when its steps are
quartered, and by 0.04 % when its mass scale goes from 0.0003 to 0.0001 (it is
quasi-static there). The reference is made at mass scale 0.0001 (:data:`DRAPE_REFERENCES`;
6.4e5 time steps with the selective tow mass; kinetic energy 0.03 % of the punch work at
0.2 in); at 0.0003 the explicit blank still rang from the impact at 0.1 in (shape 2.4 %
off the implicit one there, 0.66 % at 0.2 in). Measured against it (the implicit run at
the same mass scale, its default steps): force 1.1 %, pole half angle 6e-5°, shape 0.80 %
of the penetration at 0.1 in and 0.70 % at 0.2 in.

The comparison (:func:`compare_drape`): punch force, relative L2 over the common range, of
the implicit force (linear between its steps, 0 at 0) against the reference's *mean* punch
force over each 0.005 in row interval placed at the interval's midpoint (the explicit
contact force chatters from time step to time step; its mean over an interval is the
punch work over the travel); the pole half angle, largest difference (deg) at the
reference rows; the shape, the largest nodal distance |u − u_ref| at each shape level over
the penetration. Tolerances: the issue's 3 %, 0.5° and 2 %.

Units: inch, lbf, s, psi; angles in degrees; energies lbf·in.
"""

from __future__ import annotations

import datetime
import io
import json
import math
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__

__all__ = [
    "DRAPE_REFERENCES",
    "SHAPE_TOLERANCE",
    "DrapeComparison",
    "DrapeReference",
    "compare_drape",
    "generate_drape",
    "node_table",
    "read_drape_reference",
    "read_shape",
    "shape_path",
]

#: The issue's shape tolerance: largest nodal distance over the penetration.
SHAPE_TOLERANCE = 0.02


@dataclass(frozen=True)
class DrapeReference:
    """One drape reference: the drape case's ``--set`` overrides, the explicit settings,
    the implicit run's own overrides (its steps) and the penetrations of the shapes."""

    name: str
    description: str
    case: dict[str, object]
    explicit: dict[str, object] = field(default_factory=dict)
    implicit: dict[str, object] = field(default_factory=dict)
    shape_levels: tuple[float, ...] = ()

    def overrides(self, explicit: bool) -> list[str]:
        sets = [f"{k}={v}" for k, v in self.case.items()]
        if explicit:
            sets += [
                "solver.method=explicit",
                *(f"explicit.{k}={v}" for k, v in self.explicit.items()),
            ]
        else:
            sets += [f"{k}={v}" for k, v in self.implicit.items()]
        return sets

    def load(self, explicit: bool):
        from .config import load_case

        return load_case("drape", overrides=self.overrides(explicit))


#: The shallow drape of CI (tests/regression/test_drape.py: cell 1/2 in, 256 + 256
#: elements, to 0.2 in) with the thesis shells' bending stiffness and at mass scale
#: 0.0001: see the module docstring and benchmarks/explicit_drape_convergence.py for the
#: choice. The selective tow mass lifts the step from the tows' 3.1e-8 s to the contact's
#: 3.1e-7 s (6.4e5 steps).
DRAPE_REFERENCES: dict[str, DrapeReference] = {
    r.name: r
    for r in (
        DrapeReference(
            "drape_cell_1_2",
            "hemisphere drape, 8 x 8 in blank, cell 1/2 in (256 shells + 256 trusses), "
            "bending stiffness 3.4e-6 lbf·in, punch radius 2 in to 0.2 in at 1 in/s, mass "
            "scale 0.0001",
            {
                "mesh.cell": "0.5",
                "loading.max_penetration": 0.2,
                "loading.output_levels": "[0.1]",
                "loading.mass_scale": 0.0001,
                "medium.bending_stiffness": 3.4e-6,
            },
            {"mass": "selective", "row_interval": 0.005},
            {},
            (0.1, 0.2),
        ),
    )
}


def shape_path(path: Path) -> Path:
    return path.with_name(path.stem + "_shape.csv")


# --- nodes ----------------------------------------------------------------------------


def node_table(X: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) and u of every node sorted by reference position (x, then y; rounded to
    1e-9 in), the order that does not depend on the partition."""
    key = np.round(X[:, :2], 9)
    order = np.lexsort((key[:, 1], key[:, 0]))
    return key[order], u[order]


def read_shape(path) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """A shape file: penetration -> ((x, y), u) sorted as :func:`node_table`."""
    lines = [
        ln
        for ln in Path(path).read_text(encoding="utf-8").splitlines()
        if ln and not ln.startswith("#") and not ln.startswith("penetration")
    ]
    data = np.loadtxt(lines, delimiter=",", ndmin=2)
    out = {}
    for d in np.unique(data[:, 0]):
        rows = data[data[:, 0] == d]
        out[float(d)] = node_table(
            np.column_stack([rows[:, 1:3], np.zeros(len(rows))]), rows[:, 3:6]
        )
    return out


# --- comparison -----------------------------------------------------------------------


@dataclass(frozen=True)
class DrapeComparison:
    """An implicit drape against a reference (see the module docstring)."""

    common_end: float  # in
    force_rel_l2: float
    angle_max_diff: float  # deg
    shape: dict[float, float]  # penetration -> largest nodal distance / penetration
    points: int

    @property
    def shape_max(self) -> float:
        return max(self.shape.values()) if self.shape else math.nan

    def as_dict(self) -> dict:
        return {
            "common_end_in": self.common_end,
            "force_rel_l2": self.force_rel_l2,
            "angle_max_diff_deg": self.angle_max_diff,
            "shape_max_distance_over_penetration": {f"{k:g}": v for k, v in self.shape.items()},
            "points": self.points,
        }


def _cols(history, keys) -> dict[str, np.ndarray]:
    if isinstance(history, dict):
        return {k: np.asarray(history[k], dtype=float) for k in keys}
    return {k: np.array([r[k] for r in history], dtype=float) for k in keys}


def compare_drape(run, reference, run_shapes=None, reference_shapes=None) -> DrapeComparison:
    """Compare an implicit drape history ``run`` (rows or columns: penetration,
    punch_force, pole_half_angle) with the ``reference`` columns (penetration,
    mean_punch_force, pole_half_angle); the shapes, when given, are dicts penetration ->
    ((x, y), u) as :func:`node_table` (the run's at the reference's levels)."""
    a = _cols(run, ("penetration", "punch_force", "pole_half_angle"))
    r = _cols(reference, ("penetration", "mean_punch_force", "pole_half_angle"))
    end = float(min(a["penetration"].max(), r["penetration"].max()))
    d = np.concatenate([[0.0], a["penetration"]])
    f = np.concatenate([[0.0], a["punch_force"]])
    th = np.concatenate([[45.0], a["pole_half_angle"]])
    rd = r["penetration"]
    lo = np.concatenate([[0.0], rd[:-1]])
    sel = rd <= end * (1.0 + 1e-12)
    mid = 0.5 * (lo + rd)[sel]
    width = (rd - lo)[sel]
    f_ref = r["mean_punch_force"][sel]
    f_run = np.interp(mid, d, f)
    den = float(np.sum(f_ref**2 * width))
    l2 = math.sqrt(float(np.sum((f_run - f_ref) ** 2 * width)) / den) if den > 0 else math.inf
    dth = np.abs(np.interp(rd[sel], d, th) - r["pole_half_angle"][sel])
    shape = {}
    for level, (key_ref, u_ref) in (reference_shapes or {}).items():
        if run_shapes is None or level > end + 1e-9 or level not in run_shapes:
            continue
        key_run, u_run = run_shapes[level]
        if not np.array_equal(key_run, key_ref):
            raise ValueError("the run's nodes are not the reference's")
        shape[level] = float(np.linalg.norm(u_run - u_ref, axis=1).max() / level)
    return DrapeComparison(end, l2, float(dth.max(initial=0.0)), shape, int(sel.sum()))


# --- files ----------------------------------------------------------------------------


def _header(ref: DrapeReference, case, out, argv, command: str, what: str) -> list[str]:
    from .config import case_to_dict

    prov = {
        "name": ref.name,
        "description": ref.description,
        "file": what,
        "command": " ".join([command, *map(shlex.quote, argv)]),
        "package_version": __version__,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "case_overrides": ref.overrides(explicit=False),
        "explicit": case_to_dict(case)["explicit"],
        "status": out.status,
        "reason": out.reason,
        "final_penetration": out.final_elongation,
        "time_steps": out.steps,
        "time_step_s": out.dt,
        "min_time_step_s": out.min_dt,
        "duration_s": out.duration,
        "max_kinetic_ratio": out.max_kinetic_ratio,
        "max_kinetic_share_of_punch_work": out.max_kinetic_share,
        "final_energies": out.energies,
        "max_energy_balance_error": out.max_balance_error,
        "shape_levels": list(ref.shape_levels),
        "wall_time_s": out.wall_time,
    }
    e = out.energies
    share = e["kinetic"] / e["punch_work"] if e.get("punch_work", 0) > 0 else math.nan
    return [
        f"# dolfinx_preform explicit drape reference {ref.name} ({what}): {ref.description}",
        f"# command: {prov['command']}  (regenerates every file in tests/reference/)",
        f"# package version: {__version__}; date: {prov['date']}; serial",
        f"# case: drape {' '.join('--set ' + s for s in prov['case_overrides'])}",
        f"# explicit: {json.dumps(prov['explicit'])}",
        f"# outcome: {out.status}: {out.reason}; {out.steps} time steps of {out.dt:.4g} s "
        f"(smallest {out.min_dt:.4g} s) over {out.duration:g} s; kinetic energy at the end "
        f"{share:.3g} of the punch work",
        "# units: penetration in, force lbf, angles deg, time s, energies lbf·in, "
        "positions and displacements in",
        "# provenance: " + json.dumps(prov),
    ]


def generate_drape(ref: DrapeReference, directory: Path, argv, command: str, comm=None) -> Path:
    """Run the explicit drape ``ref`` and write its two files (rank 0). Collective."""
    from mpi4py import MPI

    from .cases.drape_explicit import EXPLICIT_DRAPE_COLUMNS, ExplicitDrape
    from .results import _cell, _csv_line

    comm = comm or MPI.COMM_WORLD
    case = ref.load(explicit=True)
    run = ExplicitDrape(case, comm)
    shapes: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def on_step(row, milestone):
        for level in ref.shape_levels:
            if abs(row["penetration"] - level) < 1e-9:
                shapes[level] = node_table(*run.drape.gathered_nodes())

    out = run.run(on_step=on_step)
    if out.status != "completed" or set(shapes) != set(ref.shape_levels):
        raise RuntimeError(f"{ref.name}: {out.status}: {out.reason}")
    path = directory / f"{ref.name}.csv"
    if comm.rank == 0:
        directory.mkdir(parents=True, exist_ok=True)
        lines = [ln.encode() + b"\n" for ln in _header(ref, case, out, argv, command, "history")]
        lines.append(_csv_line(EXPLICIT_DRAPE_COLUMNS))
        for row in out.history:
            lines.append(_csv_line([_cell(c, row[c]) for c in EXPLICIT_DRAPE_COLUMNS]))
        path.write_bytes(b"".join(lines))
        text = _header(ref, case, out, argv, command, "shape")
        text.append("penetration,x,y,ux,uy,uz")
        for level in ref.shape_levels:
            key, u = shapes[level]
            for p, w in zip(key, u, strict=True):
                text.append(",".join(repr(float(v)) for v in (level, p[0], p[1], *w)))
        shape_path(path).write_text("\n".join(text) + "\n", encoding="utf-8")
    return path


def read_drape_reference(path) -> tuple[dict[str, np.ndarray], dict]:
    """A drape history reference: (columns, provenance)."""
    text = Path(path).read_text(encoding="utf-8")
    prov: dict = {}
    body = []
    for line in text.splitlines():
        if line.startswith("# provenance: "):
            prov = json.loads(line[len("# provenance: ") :])
        elif not line.startswith("#"):
            body.append(line)
    data = np.genfromtxt(io.StringIO("\n".join(body)), delimiter=",", names=True)
    return {n: np.atleast_1d(data[n]).astype(float) for n in data.dtype.names}, prov
