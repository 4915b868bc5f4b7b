"""McBride–Chen jamming angle and the box strains."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dolfinx_preform.exceptions import InputError
from dolfinx_preform.geometry import box_strains, jamming_angle


def test_thesis_jamming_angle():
    # Issue 2 / BRIEF §3: w0 = 0.21 in, s0 = 0.25 in (thesis Table 1) -> 59.16° full.
    j = jamming_angle(0.21, 0.25)
    assert j.full_angle == pytest.approx(59.16, abs=0.005)
    assert j.half_angle == pytest.approx(j.full_angle / 2)
    # box strains: ln(cos θ / cos 45°), ln(sin θ / sin 45°) at θ = 29.58°
    t = math.radians(j.half_angle)
    assert j.log_strain_length == pytest.approx(math.log(math.cos(t) / math.cos(math.pi / 4)))
    assert j.log_strain_width == pytest.approx(math.log(math.sin(t) / math.sin(math.pi / 4)))
    assert j.eng_strain_width == pytest.approx(math.exp(j.log_strain_width) - 1)


def test_touching_tows_are_jammed_from_the_start():
    # w0 = s0: sin²(π/4) = ½, arccos ½ = π/3, exponent 1, θ_IJ = arcsin 1 = 90°.
    assert jamming_angle(0.25, 0.25).full_angle == pytest.approx(90.0)


def test_brief_thresholds_as_box_angles():
    # BRIEF §3: the log-strain thresholds -0.45 and -0.80 are half angles 26.8° and 18.5°.
    assert box_strains(26.8)["log_width"] == pytest.approx(-0.45, abs=1e-3)
    assert box_strains(18.5)["log_width"] == pytest.approx(-0.80, abs=2e-3)


@pytest.mark.parametrize(
    ("w0", "s0", "field"),
    [
        (0.3, 0.25, "tow_width"),  # wider than its spacing
        (-0.21, 0.25, "tow_width"),
        (0.0, 0.25, "tow_width"),
        (0.21, 0.0, "tow_spacing"),
        (0.21, float("inf"), "tow_spacing"),
        ("wide", 0.25, "tow_width"),
    ],
)
def test_bad_inputs(w0, s0, field):
    with pytest.raises(InputError) as e:
        jamming_angle(w0, s0)
    assert e.value.field == field


@given(ratio=st.floats(0.01, 1.0), s0=st.floats(0.05, 1.0))
def test_property_angle_between_0_and_90(ratio, s0):
    # (The formula is dimensional and not monotonic in w0 for every s0 -- hypothesis
    # found 44.63° at w0/s0 = 0.25 and 44.34° at 0.2625 for s0 = 1 in -- so only the
    # range is a property.)
    a = jamming_angle(ratio * s0, s0).full_angle
    assert 0.0 < a <= 90.0 + 1e-9


@pytest.mark.parametrize("s0", [0.1, 0.25, 1.0])
def test_angle_tends_to_90_as_the_gap_closes(s0):
    assert jamming_angle(s0 * (1 - 1e-9), s0).full_angle == pytest.approx(90.0, abs=0.01)
