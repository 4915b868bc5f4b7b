"""Calibration: fit chosen case parameters to a measured force–elongation curve.

The thesis fitted the transition medium's moduli by trial and error; here it is a bounded
nonlinear least-squares problem solved by :func:`scipy.optimize.least_squares` (trust
region reflective, forward-difference Jacobian):

    minimise  ½ Σ_i r_i(p)²,   r_i = (F(e_i; p) − F_i) / F_max

over the chosen parameters p (dotted case keys, e.g. ``medium.E1``), where F(e_i; p) is
the axial force of the case run with p at the measured elongation e_i (the load steps
land on every e_i: they are the run's output levels, so nothing is interpolated), F_i the
measured force and F_max = max |F_i|. Each parameter is scaled by its start value
(x = p / p0) and bounded by the schema's range (an open bound such as E1 > 0 is closed
a relative 1e-6 inside). A point the run does not reach (it stopped at its kinematic
limit first) is scored with the model force 0, and reported.

Reported (``calibration.json``): the start and fitted parameters with their bounds; the
fit's residual (RMS in lbf, RMS relative error over the points above 1 % of F_max, the
largest absolute error); per parameter its sensitivity, the RMS over the points of
∂F/∂ln p / F_max (the force change, as a fraction of F_max, per unit relative change of
the parameter), and its approximate standard error from the Gauss–Newton covariance
s² (JᵀJ)⁻¹, s² = Σ r² / (m − n); the correlation matrix of the parameters. Also written:
``calibration.png`` (measured against fitted, with residuals), ``fitted_case.toml``
(the case with the fitted values) and ``fitted_history.csv``.

Units: inch, lbf, s, psi; elongations as fractions of the specimen length.
"""

from __future__ import annotations

import csv
import io
import math
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import InputError

__all__ = ["CalibrationResult", "calibrate", "parameter_bounds", "read_curve"]

REPORT_FILE = "calibration.json"
PLOT_FILE = "calibration.png"

#: Ranges of the transition medium's parameters (checked by TransitionMediumParameters,
#: not carried as pydantic bounds): (lower, upper, lower open, upper open).
_MEDIUM_RANGES = {
    **{k: (0.0, math.inf, True, True) for k in ("E1", "E2", "E3", "G", "thickness")},
    **{k: (-1.0, 0.5, True, True) for k in ("nu1", "nu2", "nu3")},
    "capa": (0.0, 1.0, True, False),
    "eps_stage2": (-math.inf, 0.0, True, True),
    "eps_stage3": (-math.inf, 0.0, True, True),
}


def read_curve(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """A measured curve: a CSV file with columns ``elongation`` (fraction of L) and
    ``force`` (lbf), a header line naming them (other columns ignored).

    The elongations must be strictly increasing in (0, 1]; all values finite.
    """
    name = os.fspath(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(name, f"cannot read it ({e}): must be a readable CSV file") from None
    rows = [r for r in csv.reader(io.StringIO(text)) if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise InputError(name, "empty: must be a CSV file with columns elongation, force")
    header = [h.strip() for h in rows[0]]
    for col in ("elongation", "force"):
        if col not in header:
            raise InputError(
                name,
                f"header {','.join(header)} has no {col!r} column: must name "
                "elongation (fraction of L) and force (lbf)",
            )
    je, jf = header.index("elongation"), header.index("force")
    e, f = [], []
    for n, r in enumerate(rows[1:], start=2):
        try:
            e.append(float(r[je]))
            f.append(float(r[jf]))
        except (ValueError, IndexError):
            raise InputError(f"{name}: line {n}", f"{r!r}: must hold two numbers") from None
    e_a, f_a = np.array(e), np.array(f)
    if len(e_a) < 1:
        raise InputError(name, "no data rows: must hold at least one point")
    if not (np.isfinite(e_a).all() and np.isfinite(f_a).all()):
        raise InputError(name, "a value is not finite: must be finite numbers")
    if not (e_a[0] > 0 and e_a[-1] <= 1 and np.all(np.diff(e_a) > 0)):
        raise InputError(
            f"{name}: elongation", "must be strictly increasing in (0, 1] (fraction of L)"
        )
    return e_a, f_a


def parameter_bounds(case, key: str) -> tuple[float, float]:
    """The closed bounds used for the dotted key ``key`` of ``case`` (schema ranges; an
    open bound moved a relative 1e-6 inside)."""
    import annotated_types

    parts = key.split(".")
    model = type(case)
    info = None
    for i, part in enumerate(parts):
        if part not in model.model_fields:
            raise InputError(key, f"unknown key; allowed keys: {', '.join(model.model_fields)}")
        info = model.model_fields[part]
        ann = info.annotation
        if i < len(parts) - 1:
            if not (isinstance(ann, type) and hasattr(ann, "model_fields")):
                raise InputError(key, f"{'.'.join(parts[: i + 1])} is a value, not a table")
            model = ann
    value = _get(case, key)
    if not isinstance(value, float) or isinstance(value, bool):
        raise InputError(key, f"{value!r} is not a real number: only real parameters can be fitted")
    lo, hi, lo_open, hi_open = -math.inf, math.inf, True, True
    if parts[0] == "medium" and parts[-1] in _MEDIUM_RANGES:
        lo, hi, lo_open, hi_open = _MEDIUM_RANGES[parts[-1]]
    for m in info.metadata if info is not None else ():
        if isinstance(m, annotated_types.Gt):
            lo, lo_open = float(m.gt), True
        elif isinstance(m, annotated_types.Ge):
            lo, lo_open = float(m.ge), False
        elif isinstance(m, annotated_types.Lt):
            hi, hi_open = float(m.lt), True
        elif isinstance(m, annotated_types.Le):
            hi, hi_open = float(m.le), False
    scale = max(abs(value), 1e-12)
    if lo_open and math.isfinite(lo):
        lo += 1e-6 * max(abs(lo), scale)
    if hi_open and math.isfinite(hi):
        hi -= 1e-6 * max(abs(hi), scale)
    return lo, hi


def _get(case, key: str) -> Any:
    v = case
    for part in key.split("."):
        v = getattr(v, part)
    return v


@dataclass
class CalibrationResult:
    """The outcome of :func:`calibrate`: fitted values, fit quality, sensitivities."""

    parameters: dict[str, float]
    start: dict[str, float]
    success: bool
    message: str
    report: dict[str, Any]
    directory: Path
    case: Any = None
    history: dict[str, np.ndarray] = field(default_factory=dict)


class _Evaluator:
    """F(e_i; p): runs the case in a scratch directory and returns its force at e_i."""

    def __init__(self, case_name, config, base, keys, elongations, comm, scratch, bar):
        self.case_name, self.config, self.base = case_name, config, list(base)
        self.keys, self.e = list(keys), elongations
        self.comm, self.scratch, self.bar = comm, scratch, bar
        levels = ", ".join(repr(float(x)) for x in elongations)
        self.fixed = [
            f"loading.max_elongation={float(elongations[-1])!r}",
            f"loading.output_levels=[{levels}]",
            "output.fields=false",
            "output.plots=false",
        ]
        self.evaluations = 0
        self.unreached = 0

    def case(self, p: Sequence[float]):
        from .api import setting
        from .cases.registry import resolve_case

        values = [setting(k, float(v)) for k, v in zip(self.keys, p, strict=True)]
        return resolve_case(self.case_name, self.config, [*self.base, *self.fixed, *values])

    def history(self, p: Sequence[float]) -> dict[str, np.ndarray]:
        from .cases.registry import run_function
        from .results import _on_rank0, read_history

        case = self.case(p)
        self.evaluations += 1
        run_dir = self.scratch / f"e{self.evaluations:04d}"
        on_step = self.bar.run_task(f"evaluation {self.evaluations}", case.loading.max_elongation)
        try:
            run_function(case)(case, run_dir, self.comm, on_step=on_step)
            self.comm.barrier()
            h = read_history(run_dir / "history.csv")
        finally:
            self.comm.barrier()
            _on_rank0(self.comm, lambda: shutil.rmtree(run_dir, ignore_errors=True))
        return h

    def forces(self, p: Sequence[float]) -> tuple[np.ndarray, int, dict]:
        """Model forces at the measured elongations (0 where not reached), how many
        points were not reached, and the run's history."""
        h = self.history(p)
        out = np.zeros(len(self.e))
        reached = 0
        for i, e in enumerate(self.e):
            j = np.flatnonzero(np.isclose(h["elongation"], e, rtol=0, atol=1e-12))
            if j.size:
                out[i] = h["force"][j[0]]
                reached += 1
        return out, len(self.e) - reached, h


def calibrate(
    curve: str | os.PathLike | tuple[Sequence[float], Sequence[float]],
    parameters: Sequence[str],
    out: str | os.PathLike,
    *,
    case: str = "bias-extension",
    config: str | os.PathLike | None = None,
    settings: Mapping[str, Any] | Sequence[str] | None = None,
    start: Mapping[str, float] | None = None,
    max_evaluations: int = 40,
    diff_step: float = 1e-3,
    tolerance: float = 1e-8,
    comm=None,
    progress: bool = False,
) -> CalibrationResult:
    """Fit ``parameters`` (dotted keys) of ``case`` to the measured ``curve`` (a CSV file
    for :func:`read_curve`, or arrays (elongation fraction, force lbf)); write the report,
    plot, fitted case and history into ``out`` (new or empty). See the module docstring.

    ``start``: start values by key (default: the case's values); ``max_evaluations``: the
    budget of model runs (scipy's ``max_nfev``; the finite-difference Jacobian's runs,
    one per parameter and iteration, come on top);
    ``diff_step``: relative finite-difference step; ``tolerance``: scipy's ftol, xtol and
    gtol (relative changes of the cost and the parameters, and the gradient's norm at
    which the fit stops). Collective under MPI.
    """
    from scipy.optimize import least_squares

    from .api import _overrides, setting
    from .cases.registry import resolve_case
    from .config import case_to_toml
    from .progress import Progress, progress_wanted
    from .results import _on_rank0, write_json_atomic

    if comm is None:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    if isinstance(curve, str | os.PathLike):
        e_meas, f_meas = read_curve(curve)
        curve_name = os.fspath(curve)
    else:
        e_meas, f_meas = (np.asarray(a, dtype=float).ravel() for a in curve)
        curve_name = "(arrays)"
        if len(e_meas) != len(f_meas) or not len(e_meas):
            raise InputError("curve", "elongation and force must be equally long, non-empty")
        if not (e_meas[0] > 0 and e_meas[-1] <= 1 and np.all(np.diff(e_meas) > 0)):
            raise InputError("curve.elongation", "must be strictly increasing in (0, 1]")
    keys = list(dict.fromkeys(parameters))
    if not keys:
        raise InputError("parameters", "none given: must name at least one key to fit")
    if not isinstance(max_evaluations, int) or max_evaluations < 1:
        raise InputError("max_evaluations", f"{max_evaluations!r} must be an integer >= 1")
    if not (isinstance(tolerance, float | int) and 0 < tolerance < 1):
        raise InputError("tolerance", f"{tolerance!r} must be in (0, 1)")
    if not (isinstance(diff_step, float | int) and 0 < diff_step < 0.1):
        raise InputError("diff_step", f"{diff_step!r} must be in (0, 0.1)")
    base = _overrides(settings)
    base_case = resolve_case(case, config, base)
    bounds = {k: parameter_bounds(base_case, k) for k in keys}
    start = dict(start or {})
    for k in start:
        if k not in keys:
            raise InputError(f"start.{k}", f"is not fitted: must be one of {', '.join(keys)}")
    p0 = np.array([float(start.get(k, _get(base_case, k))) for k in keys])
    for k, v in zip(keys, p0, strict=True):
        lo, hi = bounds[k]
        if not lo <= v <= hi:
            raise InputError(f"start.{k}", f"{v:g} must be in [{lo:g}, {hi:g}]")
    resolve_case(case, config, [*base, *(setting(k, v) for k, v in zip(keys, p0, strict=True))])
    out = Path(out)

    def prepare() -> Path:
        if out.exists() and not out.is_dir():
            raise InputError("out", f"{out} is not a directory: must be a new directory")
        if out.is_dir() and any(out.iterdir()):
            raise InputError("out", f"{out} is not empty: must be a new or empty directory")
        out.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=".evaluations-", dir=out))

    scratch = _on_rank0(comm, prepare)
    scale = np.where(p0 != 0, np.abs(p0), 1.0)
    lo = np.array([bounds[k][0] for k in keys]) / scale
    hi = np.array([bounds[k][1] for k in keys]) / scale
    f_max = float(np.max(np.abs(f_meas))) or 1.0
    with Progress(progress_wanted(not progress, comm)) as bar:
        model = _Evaluator(case, config, base, keys, e_meas, comm, scratch, bar)
        cache: dict[tuple, tuple[np.ndarray, int, dict]] = {}

        def residual(x: np.ndarray) -> np.ndarray:
            key = tuple(np.round(x, 15))
            if key not in cache:
                cache[key] = model.forces(x * scale)
            forces = cache[key][0]
            return (forces - f_meas) / f_max

        try:
            cache[tuple(np.round(p0 / scale, 15))] = model.forces(p0)
            start_forces = cache[tuple(np.round(p0 / scale, 15))][0]
            fit = least_squares(
                residual,
                p0 / scale,
                bounds=(lo, hi),
                method="trf",
                diff_step=diff_step,
                max_nfev=max_evaluations,
                x_scale=1.0,
                ftol=tolerance,
                xtol=tolerance,
                gtol=tolerance,
            )
            p_fit = fit.x * scale
            key = tuple(np.round(fit.x, 15))
            if key not in cache:
                cache[key] = model.forces(p_fit)
            fitted_forces, unreached, fit_history = cache[key]
        finally:
            comm.barrier()
            _on_rank0(comm, lambda: shutil.rmtree(scratch, ignore_errors=True))
    report = _report(
        keys, p0, p_fit, bounds, fit, scale, e_meas, f_meas, fitted_forces, f_max, unreached
    )
    report |= {
        "case": case,
        "curve": curve_name,
        "evaluations": model.evaluations,
        "units": {"force": "lbf", "elongation": "fraction of the specimen length"},
    }
    fitted_case = resolve_case(
        case, config, [*base, *(setting(k, v) for k, v in zip(keys, p_fit, strict=True))]
    )

    def write() -> None:
        from .post.comparison import plot_calibration
        from .results import HistoryWriter

        (out / "fitted_case.toml").write_text(case_to_toml(fitted_case))
        with HistoryWriter(out / "fitted_history.csv", list(fit_history), None) as w:
            n = len(fit_history["elongation"])
            for i in range(n):
                w.append({k: v[i].item() for k, v in fit_history.items()})
        text = [f"{k} = {v:.5g}" for k, v in zip(keys, p_fit, strict=True)]
        text.append(f"RMS rel. error {100 * report['residual']['rms_relative']:.3g} %")
        plot_calibration(
            (e_meas, f_meas),
            (
                np.concatenate([[0.0], fit_history["elongation"]]),
                np.concatenate([[0.0], fit_history["force"]]),
            ),
            out / PLOT_FILE,
            start=(np.concatenate([[0.0], e_meas]), np.concatenate([[0.0], start_forces])),
            title=f"{case}: least-squares fit of {', '.join(keys)}",
            parameters=text,
        )

    _on_rank0(comm, write)
    write_json_atomic(out / REPORT_FILE, report, comm)
    return CalibrationResult(
        parameters=dict(zip(keys, map(float, p_fit), strict=True)),
        start=dict(zip(keys, map(float, p0), strict=True)),
        success=bool(fit.success) and unreached == 0,
        message=str(fit.message),
        report=report,
        directory=out,
        case=fitted_case,
        history=fit_history,
    )


def _report(keys, p0, p_fit, bounds, fit, scale, e, f, forces, f_max, unreached) -> dict:
    m, n = len(f), len(keys)
    r = fit.fun  # (F - F_meas) / F_max
    J = np.asarray(fit.jac, dtype=float)  # dr/dx, x = p / scale
    dlnp = J * (p_fit / scale)[None, :]  # dr/d ln p = (dF/d ln p) / F_max
    sensitivity = np.sqrt(np.mean(dlnp**2, axis=0))
    err = forces - f
    big = np.abs(f) > 0.01 * f_max
    rms_rel = float(np.sqrt(np.mean((err[big] / f[big]) ** 2))) if big.any() else float("nan")
    se = [None] * n
    corr = None
    if m > n:
        s2 = float(r @ r) / (m - n)
        cov_x = s2 * np.linalg.pinv(J.T @ J)
        sd = np.sqrt(np.clip(np.diag(cov_x), 0.0, None))
        se = list(sd * scale)
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = (cov_x / np.outer(sd, sd)).tolist()
    params = {}
    for j, k in enumerate(keys):
        params[k] = {
            "start": float(p0[j]),
            "fit": float(p_fit[j]),
            "lower": bounds[k][0],
            "upper": bounds[k][1],
            "sensitivity": float(sensitivity[j]),
            "standard_error": None if se[j] is None else float(se[j]),
            "relative_standard_error": None if se[j] is None else float(se[j] / abs(p_fit[j])),
        }
    return {
        "success": bool(fit.success) and unreached == 0,
        "message": str(fit.message),
        "scipy_status": int(fit.status),
        "parameters": params,
        "correlation": corr,
        "residual": {
            "cost": float(fit.cost),
            "rms_lbf": float(np.sqrt(np.mean(err**2))),
            "max_abs_lbf": float(np.max(np.abs(err))),
            "rms_relative": rms_rel,
            "points": m,
            "points_not_reached": int(unreached),
        },
        "measured": {"elongation": e.tolist(), "force": f.tolist()},
        "fitted_force": forces.tolist(),
    }
