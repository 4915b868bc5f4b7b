"""Implicit runs against the explicit reference histories in tests/reference/ (issue 5).

The references are made by the explicit central-difference solver on reduced
bias-extension specimens (``python -m dolfinx_preform.references``); the implicit run of
the same case runs here. Both stop at the thesis formulation's kinematic limit (a quad
about to turn non-convex: 24.7 % at cell 2/3, 21.2-21.3 % at cell 1/3), and the curves are
compared over the common range: force within 3 % (relative L2), centre half angle within
0.5° (the issue's tolerances). They are meaningful because the explicit result's own error
is far below them: a different step, loading time or mass model changes it by at most
0.43 % and 0.05° (``benchmarks/explicit_convergence.py``, results in
``benchmarks/results/explicit_convergence.json``). The implicit run uses its default
load steps (2 %): with the medium's stages integrated along each step
(``solver.stage_rule = "path"``) it is measured 0.41 % and 0.02° off at cell 2/3, 0.32 %
and 0.01° at cell 1/3 (the former "step" rule was 1.6 % / 0.36° and 2.3 % / 0.62° off at
these steps). Serially and under ``mpiexec -n 2``.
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


@pytest.mark.parametrize("name", sorted(REFERENCES))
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
