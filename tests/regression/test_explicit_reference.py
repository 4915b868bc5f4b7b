"""Implicit runs against the explicit reference histories in tests/reference/ (issue 5).

The references are made by the explicit central-difference solver on reduced
bias-extension specimens (``python -m dolfinx_preform.references``); the implicit run of
the same case runs here. The thesis-formulation ones stop at its kinematic limit (a quad
about to turn non-convex: 24.7 % at cell 2/3, 21.2-21.3 % at cell 1/3), and the curves are
compared over the common range: force within 3 % (relative L2), centre half angle within
0.5° (the issue's tolerances). They are meaningful because the explicit result's own error
is far below them: a different step, loading time or mass model changes it by at most
0.43 % and 0.05° (``benchmarks/explicit_convergence.py``, results in
``benchmarks/results/explicit_convergence.json``). The implicit run uses its default
load steps (2 %): with the medium's stages integrated along each step
(``solver.stage_rule = "path"``) it is measured 0.41 % and 0.02° off at cell 2/3, 0.32 %
and 0.01° at cell 1/3 (the former "step" rule was 1.6 % / 0.36° and 2.3 % / 0.62° off at
these steps). The sliding-tow reference goes to 26 % (every quad convex) and is
compared over all of it. Serially and under ``mpiexec -n 2``.
"""

import pytest
from mpi4py import MPI

from dolfinx_preform.cases.bias_extension import BiasExtension
from dolfinx_preform.references import (
    ANGLE_TOLERANCE,
    FORCE_TOLERANCE,
    REFERENCES,
    compare,
    read_reference,
    reference_path,
)

THESIS = sorted(n for n, r in REFERENCES.items() if r.status == "limit")
SLIDING = sorted(n for n, r in REFERENCES.items() if r.status == "completed")


@pytest.mark.parametrize("name", THESIS)
def test_implicit_matches_the_explicit_reference(name):
    ref = REFERENCES[name]
    cols, prov = read_reference(reference_path(name))
    assert prov["case_overrides"] == ref.overrides(explicit=False)
    # the implicit run at its default load steps (IMPLICIT_STEPS is empty)
    out = BiasExtension(ref.load(explicit=False), MPI.COMM_WORLD).run()
    assert out.status == "limit" and prov["status"] == "limit"
    # both stop at the same kinematic limit (measured: within 0.1 % of elongation)
    assert abs(out.final_elongation - prov["final_elongation"]) < 0.005
    c = compare(out.history, cols)
    assert c.common_end > 0.2  # at least 20 % elongation compared
    assert c.force_rel_l2 < FORCE_TOLERANCE, c
    assert c.angle_max_diff < ANGLE_TOLERANCE, c


@pytest.mark.parametrize("name", SLIDING)
def test_implicit_sliding_run_matches_the_explicit_reference_past_25_percent(name):
    """The sliding-tow variant (``model.formulation = "sliding"``) passes the thesis
    model's kinematic limit: implicit (default load steps) and explicit (central
    differences on [membrane | tows], selective tow mass, membrane nodes scaled for the
    tie; :mod:`dolfinx_preform.solver.explicit_sliding`) both reach 26 % at cell 2/3 in,
    compared over the whole range. Measured: force 0.073 % (relative L2), centre angle
    0.010° (19 implicit steps, 1.4 s; the reference 115 960 time steps of 2.59e-5 s over
    3 s; the same to 1e-9 under mpiexec -n 2). The explicit result's own spread is far
    below the tolerances (benchmarks/explicit_sliding_convergence.py, against this
    reference): loading time halved / doubled 0.12 % / 0.10 % and 0.024° / 0.017°, step
    halved (membrane mass scaled 0.14 instead of 0.96 of the tows') 0.095 % and 0.020°,
    the physical lumped mass instead of the selective and membrane scaling 0.095 % and
    0.015°."""
    ref = REFERENCES[name]
    cols, prov = read_reference(reference_path(name))
    assert prov["case_overrides"] == ref.overrides(explicit=False)
    assert prov["status"] == "completed" and prov["final_elongation"] >= 0.26 - 1e-9
    out = BiasExtension(ref.load(explicit=False), MPI.COMM_WORLD).run()
    assert out.status == "completed", out.reason
    assert all(r["min_jacobian"] > 0 for r in out.history)  # every quad convex
    c = compare(out.history, cols)
    assert c.common_end >= 0.25  # the "at least 25 %"
    assert c.force_rel_l2 < FORCE_TOLERANCE, c
    assert c.angle_max_diff < ANGLE_TOLERANCE, c
