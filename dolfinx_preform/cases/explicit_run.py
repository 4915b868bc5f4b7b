"""``solver.method = "explicit"`` in a run directory: the explicit bias-extension case
(:mod:`.bias_extension_explicit`) behind the runner's interface (:func:`.runner.run_case`).

The run directory holds what an implicit run writes (``history.csv`` with the implicit
columns, ``step`` being the time-step count and ``newton_iterations`` 0; ``summary.json``;
``case.toml``; ``fields/`` at the output levels; the plots) plus ``energy.csv``, one row
at every check (``explicit.check_every`` steps) and history row, appended and fsync'ed as
the run goes:

=================  ===========================================================
column             meaning (units)
=================  ===========================================================
time               s since the start of the ramp
elongation         d / L (fraction)
kinetic            kinetic energy ½ vᵀ M v (lbf·in)
internal           work of the internal forces (lbf·in)
external_work      work of the clamp reactions (lbf·in)
damping            energy dissipated by the mass-proportional damping (lbf·in)
kinetic_ratio      kinetic / internal (inf while the internal work is <= 0)
=================  ===========================================================

The quasi-static check is enforced: once the first 10 % of the loading time is past
(``RATIO_START``; before that the internal work is nearly zero and the ratio means
nothing), a kinetic energy above ``explicit.max_kinetic_ratio`` (5 %) of the internal
work stops the run with status ``failed`` (the rows so far are kept).
``summary.json`` reports it under ``explicit.quasi_static`` with the stable steps, the
step count, the added mass and the final energies.

Units: inch, lbf, s, psi; energies lbf·in.
"""

from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

from ..results import HistoryWriter
from .bias_extension import HISTORY_COLUMNS
from .bias_extension_explicit import RATIO_START, ExplicitBiasExtension

__all__ = ["ENERGY_COLUMNS", "ENERGY_FILE", "ExplicitRun", "explicit_case"]

ENERGY_FILE = "energy.csv"
ENERGY_COLUMNS = [
    "time",
    "elongation",
    "kinetic",
    "internal",
    "external_work",
    "damping",
    "kinetic_ratio",
]


def explicit_case(case, comm: MPI.Comm = MPI.COMM_WORLD) -> ExplicitBiasExtension:
    """The explicit bias-extension run of a validated case, set up from its
    ``[explicit]`` section (collective)."""
    x = case.explicit
    target = x.target_step if x.target_step > 0 else "auto"
    return ExplicitBiasExtension(
        case,
        comm,
        loading_time=x.loading_time if x.loading_time > 0 else None,
        mass_scaling=target if x.mass == "scaled" else None,
        selective_mass=target if x.mass == "selective" else None,
        damping=x.damping,
        safety=x.safety,
        commit_every=x.commit_every,
        check_every=x.check_every,
        row_interval=x.row_interval,
        max_kinetic_ratio=x.max_kinetic_ratio,
    )


class ExplicitRun:
    """An explicit run for :func:`.runner.run_case`.

    Attributes:
        case_run: the :class:`.bias_extension.BiasExtension` that holds the mesh, the
            system and the measures (what the runner's fields and plots read).
        explicit: the :class:`.bias_extension_explicit.ExplicitBiasExtension`.
    """

    def __init__(self, case, comm: MPI.Comm = MPI.COMM_WORLD):
        self.case = case
        self.comm = comm
        self.explicit = explicit_case(case, comm)
        self.case_run = self.explicit.implicit
        self.outcome = None
        self.resumed = None

    def resume(self, run_dir, resume_from):
        """Go on from a checkpoint (``restart.check_restart``'s result) instead of t = 0:
        restore it and reset ``history.csv`` and ``energy.csv`` to its rows (see
        :mod:`.explicit_restart`). Returns the loop state. Collective."""
        from .explicit_restart import energy_rows, restore_explicit
        from .restart import reset_history

        self.resumed = restore_explicit(self.explicit, *resume_from)
        extra = {ENERGY_FILE: (ENERGY_COLUMNS, energy_rows(self.resumed.trace))}
        reset_history(run_dir, HISTORY_COLUMNS, self.resumed.history, self.comm, extra=extra)
        return self.resumed

    def run(self, run_dir, on_step, *, frames=None):
        """Run into ``run_dir``; ``on_step(row, milestone, None)`` after each history row
        (the runner's callback; no Newton result). Writes ``energy.csv`` and a restart
        checkpoint every ``output.checkpoint_every`` rows (with ``frames``, the runner's
        pictures so far)."""
        from ..config import case_to_dict
        from .explicit_restart import ExplicitCheckpointer

        checkpointer = ExplicitCheckpointer(
            run_dir,
            self.case.output.checkpoint_every,
            case_to_dict(self.case),
            self.comm,
            frames if frames is not None else [],
        )
        with HistoryWriter(Path(run_dir) / ENERGY_FILE, ENERGY_COLUMNS, self.comm) as energy:
            self.outcome = self.explicit.run(
                on_step=lambda row, milestone: on_step(
                    {k: row[k] for k in HISTORY_COLUMNS}, milestone, None
                ),
                on_energy=energy.append,
                resume=self.resumed,
                checkpoint=checkpointer,
            )
        return self.outcome

    def summary(self) -> dict:
        """The explicit run's numbers for ``summary.json`` (after :meth:`run`)."""
        out = self.outcome
        x = self.case.explicit
        return {
            "time_step": out.dt,
            "min_time_step": out.min_dt,
            "time_steps": out.steps,
            "loading_time": out.loading_time,
            "mass": x.mass,
            "stable_step": out.stable,
            "added_mass_ratio": out.added_mass_ratio,
            "selective_factor": out.selective_factor,
            "selective_lag": out.selective_lag,
            "quasi_static": {
                "max_kinetic_ratio": out.max_kinetic_ratio,
                "allowed": x.max_kinetic_ratio,
                "after_loading_time_fraction": RATIO_START,
                "passed": bool(out.max_kinetic_ratio <= x.max_kinetic_ratio),
            },
            "max_energy_balance_error": out.max_balance_error,
            "energies": out.energies,
            "units": {"time": "s", "energy": "lbf·in", "mass": "lbf·s²/in"},
        }
