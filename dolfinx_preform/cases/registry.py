"""The registry of cases: one entry per case, everything the command line and the API need.

A case is

* a schema: a model in :data:`dolfinx_preform.config.CASES` under the case's name (a
  ``case`` literal field and one table per section);
* a runner: ``run(case, out, comm, *, restart=False, on_step=None) -> (outcome, run_dir)``
  with ``outcome.status`` (completed | limit | failed), ``outcome.reason`` and
  ``outcome.history`` (list of rows) and ``on_step(row, milestone, newton_result)``
  called after every converged step;
* a case file in ``demos/`` holding its defaults, commented (the test suite checks that
  the file and the schema's built-in defaults agree), the base of ``preform run CASE``.

Adding a case is one entry in :data:`CASE_REGISTRY` (plus its schema in ``config.CASES``).
Runners are named as ``"module:function"`` and imported only when a case runs, so the
command line's argument checks never import DOLFINx.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..exceptions import InputError

__all__ = ["CASE_REGISTRY", "DEMOS", "CaseEntry", "case_entry", "case_file", "resolve_case"]

#: The demos/ directory of the source tree (where the case files ship).
DEMOS = Path(__file__).resolve().parents[2] / "demos"


def _load(spec: str) -> Callable:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class CaseEntry:
    """One case: its runner, its case file in demos/, a title, and its pictures.

    ``runner``, ``replot`` and ``study_plot`` are ``"module:function"`` names:
    ``replot(run_dir, target_dir) -> [paths]`` re-draws a run's pictures (``preform
    plot``; it may return :class:`~..post.plots.Pictures`, whose ``notes`` name the
    pictures it could not draw), ``study_plot(members, study, path) -> path`` draws a
    study's comparison (members: id -> record with ``run_dir``, ``settings``,
    ``status``). None: the case has no such picture (a study then writes its table
    only).
    """

    runner: str
    case_file: str
    title: str
    replot: str | None = None
    study_plot: str | None = None

    def run_function(self) -> Callable:
        return _load(self.runner)

    def replot_function(self) -> Callable | None:
        return None if self.replot is None else _load(self.replot)

    def study_plot_function(self) -> Callable | None:
        return None if self.study_plot is None else _load(self.study_plot)


#: Case name -> entry. The names are those of ``config.CASES``.
CASE_REGISTRY: dict[str, CaseEntry] = {
    "bias-extension": CaseEntry(
        runner="dolfinx_preform.cases.runner:run_case",
        case_file="bias_extension.toml",
        title="bias extension (uniaxial) test of a ±45° checkerboard preform",
        replot="dolfinx_preform.post.replot:replot_bias_extension",
        study_plot="dolfinx_preform.post.comparison:plot_study_comparison",
    ),
    "drape": CaseEntry(
        runner="dolfinx_preform.cases.runner:run_case",
        case_file="drape.toml",
        title="hemisphere drape of a ±45° checkerboard blank",
        replot="dolfinx_preform.post.replot:replot_drape",
    ),
}


def case_entry(name: str) -> CaseEntry:
    """The registry entry of case ``name``; InputError ``case`` if there is none."""
    if name not in CASE_REGISTRY:
        raise InputError(
            "case", f"{name!r} is not a known case: must be one of {', '.join(CASE_REGISTRY)}"
        )
    return CASE_REGISTRY[name]


def case_file(name: str) -> Path | None:
    """The shipped case file of ``name`` (``demos/<file>``), or None outside a source tree
    (then the schema's built-in defaults, equal to it, apply)."""
    path = DEMOS / case_entry(name).case_file
    return path if path.is_file() else None


def resolve_case(
    name: str,
    config: str | os.PathLike | None = None,
    overrides: Sequence[str] = (),
):
    """The validated case ``name``: its shipped case file, then ``config``, then each
    ``KEY=VALUE`` of ``overrides`` (see :func:`dolfinx_preform.config.load_case`)."""
    from ..config import load_case

    files = [f for f in (case_file(name), config) if f is not None]
    return load_case(name, config=files, overrides=overrides)


def run_function(case) -> Callable:
    """The runner of a validated case model (by its ``case`` name)."""
    return case_entry(case.case).run_function()
