"""The thesis' unit-cell comparison at the CI sizes (``study_sizes(reduced=True)``):
what each model shows, and the same answer serially and under ``mpiexec -n 2``."""

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform.cases.unit_cell_study import jamming, run_study


@pytest.fixture(scope="module")
def study():
    return run_study(reduced=True, comm=MPI.COMM_WORLD)


def test_pinned_model_jams_near_18_degrees(study):
    pin = study["rack_edge_pinned"]
    assert pin["status"] == "completed"
    jam = pin["jamming"]
    # thesis §3.4.1: tuned to jam at an 18° half angle, jamming "starts at around 30 %
    # overall elongation". THESIS_TUNED (C30 = 100 psi) was picked on the full-size mesh
    # (knee at 31.7 %, 17.98°, benchmarks/results/unit_cells.json); the CI mesh (12 × 5
    # rhombus rows) measured 30.9 % and 19.15°, hence the bands.
    assert 0.27 < jam["knee_elongation"] < 0.35
    assert 16.0 < jam["knee_half_angle"] < 21.0
    # the two straight lines: friction before, post-jamming stiffness after (x 1e4+)
    assert jam["stiffness_ratio"] > 1e3
    f = np.asarray(pin["history"]["force"])
    assert np.all(np.diff(f) > 0)
    # before jamming the centre scissors freely: by 10 % it has closed by > 5°
    e = np.asarray(pin["history"]["elongation"])
    a = np.asarray(pin["history"]["center_half_angle"])
    assert a[0] - np.interp(0.10, e, a) > 5.0


def test_tongue_and_groove_shows_the_cyclic_eps_xx_the_checkerboard_does_not(study):
    tg, cb = study["tongue_groove"]["eps_xx"], study["checkerboard"]["eps_xx"]
    assert study["tongue_groove"]["status"] == study["checkerboard"]["status"] == "completed"
    # measured at the CI size (10 % elongation): tongue and groove spread 29 %,
    # alternation −0.99, oscillation 0.42; checkerboard spread 1.5 %, oscillation 0.06
    assert tg["column_alternation"] < -0.9  # neighbouring columns vary in opposite senses
    assert tg["column_spread"] > 0.15
    assert cb["column_spread"] < 0.05
    assert tg["oscillation"] > 4 * cb["oscillation"]
    # both carry about the same mean strain: the difference is the pattern, not the load
    assert abs(tg["mean_eps_xx"] - cb["mean_eps_xx"]) < 0.1 * cb["mean_eps_xx"]


def test_jamming_detector_on_a_known_curve():
    # two straight lines F = e (e < 0.3) and F = 1000 (e − 0.3) + 0.3 meet at e = 0.3
    e = np.linspace(0.0, 0.4, 41)
    f = np.where(e < 0.3, e, 1000.0 * (e - 0.3) + 0.3)
    a = 50.0 - 100.0 * e
    jam = jamming(e, f, a)
    assert jam["knee_elongation"] == pytest.approx(0.3, abs=1e-9)
    assert jam["knee_half_angle"] == pytest.approx(20.0, abs=1e-6)
    assert jam["stiffness_ratio"] == pytest.approx(1000.0, rel=1e-9)


@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="compares COMM_SELF with COMM_WORLD")
def test_serial_and_parallel_agree(study):
    ref = run_study(reduced=True, comm=MPI.COMM_SELF)
    for key in ("rack_edge_pinned", "tongue_groove", "checkerboard"):
        assert ref[key]["status"] == study[key]["status"]
        for col in ("elongation", "force", "center_half_angle"):
            np.testing.assert_allclose(
                study[key]["history"][col], ref[key]["history"][col], rtol=1e-8, atol=1e-12
            )
    for key in ("tongue_groove", "checkerboard"):
        for m in ("column_spread", "oscillation", "column_alternation", "mean_eps_xx"):
            np.testing.assert_allclose(study[key]["eps_xx"][m], ref[key]["eps_xx"][m], rtol=1e-8)
