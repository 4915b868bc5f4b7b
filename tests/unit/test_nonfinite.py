"""Non-finite residuals, solutions or measures fail the step (cut back), never a result.

A NaN is injected once, into the attempt of step 3, in three places: the residual that
SNES sees, the solution Newton returns (after a converged solve) and the reaction force
checked before a step is accepted. Each time step 3 takes a second attempt with a
smaller increment, and every row written is finite.
"""

import math

import numpy as np
import pytest

from dolfinx_preform.cases.bias_extension import BiasExtension
from dolfinx_preform.cases.runner import run_case
from dolfinx_preform.config import load_case
from dolfinx_preform.results import read_history

SETS = ["mesh.cell=2/3", "loading.max_elongation=0.03", "output.plots=false"]


@pytest.fixture
def case():
    return load_case("bias-extension", overrides=SETS)


class _Arm:
    """Armed by the on_step callback of step 2: the next call of the hook injects."""

    def __init__(self):
        self.armed = False
        self.fired = 0

    def on_step(self, row, milestone, newton):
        if row["step"] == 2:
            self.armed = True

    def fire(self) -> bool:
        if self.armed:
            self.armed = False
            self.fired += 1
            return True
        return False


def _check(outcome, arm, reference):
    assert arm.fired == 1
    assert outcome.status == "completed"
    rows = outcome.history
    assert rows[2]["attempts"] == 2  # step 3 was cut back once
    # the second attempt took a smaller increment than the one that failed
    ref = {r["step"]: r for r in reference.history}
    assert rows[2]["elongation"] - rows[1]["elongation"] < (
        ref[3]["elongation"] - ref[2]["elongation"]
    )
    for r in rows:
        assert all(math.isfinite(float(v)) for v in r.values()), r


@pytest.fixture
def reference(case, comm):
    return BiasExtension(case, comm).run()


def test_nan_residual_is_a_failed_step(case, reference, comm):
    run = BiasExtension(case, comm)
    arm = _Arm()
    original = run.system.assemble_unconstrained_residual

    def residual(x, F):
        original(x, F)
        if arm.fire():
            F.array[:] = np.nan  # (the Dirichlet rows are overwritten afterwards)

    run.system.assemble_unconstrained_residual = residual
    _check(run.run(on_step=arm.on_step), arm, reference)


def test_nan_solution_is_a_failed_step(case, reference, comm):
    run = BiasExtension(case, comm)
    arm = _Arm()

    class Snes:  # the real SNES, with a NaN written into one converged solution
        def __init__(self, snes):
            self._snes = snes

        def solve(self, b, x):
            self._snes.solve(b, x)
            if arm.fire():
                x.array[:1] = np.nan

        def __getattr__(self, name):
            return getattr(self._snes, name)

    run.newton.snes = Snes(run.newton.snes)
    _check(run.run(on_step=arm.on_step), arm, reference)


def test_nan_force_in_the_converged_state_is_a_failed_step(case, reference, comm):
    run = BiasExtension(case, comm)
    arm = _Arm()
    original = run.system.reaction
    run.system.reaction = lambda dofs: math.nan if arm.fire() else original(dofs)
    _check(run.run(on_step=arm.on_step), arm, reference)


def test_nan_everywhere_stops_the_run_as_failed_with_finite_rows(case, shared_tmp, comm):
    """A step that is non-finite at every attempt: the run stops (failed), keeps its rows."""
    import dolfinx_preform.cases.bias_extension as be

    state = {"on": False}

    def on_step(row, milestone, newton):
        state["on"] = row["step"] >= 2

    original = be.CoupledSystem.assemble_unconstrained_residual

    def residual(self, x, F):
        original(self, x, F)
        if state["on"]:
            F.array[:] = np.inf

    be.CoupledSystem.assemble_unconstrained_residual = residual
    try:
        outcome, run_dir = run_case(case, shared_tmp / "run", comm, on_step=on_step)
    finally:
        be.CoupledSystem.assemble_unconstrained_residual = original
    assert outcome.status == "failed"
    assert "loading.min_step" in outcome.reason
    comm.barrier()
    h = read_history(run_dir / "history.csv")
    assert len(h["step"]) == 2
    assert all(np.isfinite(v).all() for v in h.values())
