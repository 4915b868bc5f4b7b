"""The reference-history comparison (dolfinx_preform.references) on synthetic curves."""

import math

import numpy as np
import pytest

from dolfinx_preform.references import (
    ANGLE_TOLERANCE,
    FORCE_TOLERANCE,
    REFERENCES,
    compare,
    read_reference,
)


def _curve(e, scale=1.0, angle_shift=0.0):
    return {
        "elongation": e,
        "force": scale * (e + 20 * e**3),
        "center_half_angle": 45.0 - 100 * e + angle_shift,
    }


def test_identical_curves_on_other_points_agree_to_the_interpolation_error():
    ref = _curve(np.arange(1, 101) * 0.0025)  # dense, to 25 %
    run = _curve(np.array([0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.24]))
    c = compare(run, ref)
    assert c.common_end == pytest.approx(0.24)
    assert c.points == 8
    # linear interpolation of e + 20 e³ at spacing h = 0.0025: error <= h²/8 · 120 e ~ 2e-5
    assert c.force_rel_l2 < 1e-4
    assert c.angle_max_diff < 1e-12  # the angle is linear: interpolated exactly
    assert c.passes()


def test_a_scaled_force_and_a_shifted_angle_are_measured():
    e = np.arange(1, 81) * 0.0025
    c = compare(_curve(e, scale=1.05, angle_shift=0.3), _curve(e))
    assert c.force_rel_l2 == pytest.approx(0.05, rel=1e-12)
    # the initial state (45° at e = 0) is common to both; the shift shows at every row
    assert c.angle_max_diff == pytest.approx(0.3, rel=1e-9)
    assert not c.passes()
    assert c.passes(force_tol=0.06)
    assert not compare(_curve(e, angle_shift=0.6), _curve(e)).passes()


def test_the_common_range_is_the_shorter_run():
    ref = _curve(np.arange(1, 81) * 0.0025)  # to 20 %
    run = _curve(np.array([0.05, 0.1, 0.15, 0.2, 0.22, 0.25]), scale=1.0)
    c = compare(run, ref)
    assert c.common_end == pytest.approx(0.2)
    assert c.points == 4


def test_issue_tolerances():
    assert (FORCE_TOLERANCE, ANGLE_TOLERANCE) == (0.03, 0.5)
    assert math.isinf(
        compare(
            _curve(np.array([0.1])) | {"force": np.zeros(1)},
            _curve(np.array([0.1])) | {"force": np.zeros(1)},
        ).force_rel_l2
    )


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_reference_files_carry_their_provenance(name):
    from dolfinx_preform.references import reference_path

    cols, prov = read_reference(reference_path(name))
    text = reference_path(name).read_text()
    assert "# command: python -m dolfinx_preform.references" in text
    assert "# package version: " in text and "date: " in text
    for key in ("command", "package_version", "date", "case_overrides", "explicit", "status"):
        assert key in prov
    assert prov["status"] == REFERENCES[name].status and prov["max_kinetic_ratio"] < 0.05
    assert prov["case_overrides"] == REFERENCES[name].overrides(explicit=False)
    assert cols["elongation"][-1] == pytest.approx(prov["final_elongation"], rel=1e-12)
    assert np.all(np.diff(cols["elongation"]) > 0)
    assert np.all(cols["kinetic_energy"] < 0.05 * cols["internal_energy"] + 1e-12)
