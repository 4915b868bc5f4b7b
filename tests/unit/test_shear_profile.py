"""The drape's shear-profile report (post/shear_profile.py): the pin-jointed net's shear
at any point of the undeformed blank, and the CSV, summary and plot of a run's
profiles."""

import csv
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dolfinx_preform.post.shear_profile import (
    NET_DIVISIONS,
    PROFILE_COLUMNS,
    line_direction,
    line_offset,
    net_shear,
    plot_profiles,
    profile_summary,
    write_profiles,
)
from dolfinx_preform.post.theory import pin_jointed_net_on_sphere

R = 2.0  # the thesis punch, in


def test_the_net_is_read_at_its_own_crossings():
    """At the net's crossings the interpolant returns the net's own shear: crossing
    (i, j) sits at spacing · (i e₊ + j e₋), e± = (±1, 1)/√2."""
    spacing = R / NET_DIVISIONS
    ij, _P, shear = pin_jointed_net_on_sphere(R, spacing, 40)
    ok = np.isfinite(shear) & (np.abs(ij).max(axis=1) <= 30)
    ij, shear = ij[ok], shear[ok]
    e_plus, e_minus = np.array([1.0, 1.0]) / math.sqrt(2), np.array([-1.0, 1.0]) / math.sqrt(2)
    xy = spacing * (ij[:, :1] * e_plus + ij[:, 1:] * e_minus)
    np.testing.assert_allclose(net_shear(R, xy), shear, rtol=1e-12, atol=1e-12)
    assert shear.max() > 5.0  # the check can fail: the net does shear off its generators


@given(
    r=st.floats(0.0, 2.4, allow_nan=False),
    phi=st.floats(0.0, 2 * math.pi, allow_nan=False),
)
def test_the_net_keeps_the_squares_symmetries_and_does_not_shear_on_its_generators(r, phi):
    """The net's shear field keeps the eight symmetries of the square (its generators
    are the blank's diagonals) and vanishes on the generators; it is largest on the
    axes, between them."""
    x, y = r * math.cos(phi), r * math.sin(phi)
    images = [(x, y), (y, x), (-x, y), (x, -y), (-y, -x), (-x, -y), (y, -x), (-y, x)]
    s = net_shear(R, images)
    np.testing.assert_allclose(s, s[0], rtol=1e-9, atol=1e-9)
    on_diagonal = net_shear(R, [(r / math.sqrt(2), r / math.sqrt(2))])[0]
    assert on_diagonal == pytest.approx(0.0, abs=1e-9)
    assert net_shear(R, [(r, 0.0)])[0] >= s[0] - 1e-9


def test_the_net_has_no_value_past_its_reach():
    """The net covers the upper hemisphere only: nothing at 4 in from the pole."""
    assert np.isnan(net_shear(R, [(4.0, 0.0)])).all()
    assert np.isfinite(net_shear(R, [(1.0, 0.0)])).all()


def test_the_net_depends_on_the_distance_over_the_radius_only():
    """A punch twice as large shears its net at twice the distance as the thesis punch
    at the distance: the net's spacing scales with the radius, so its cost stays put."""
    xy = np.array([[0.3, 0.1], [0.9, -0.2], [1.2, 0.0]])
    np.testing.assert_allclose(net_shear(2 * R, 2 * xy), net_shear(R, xy), rtol=1e-12)


def test_the_lines_and_their_offsets():
    assert line_direction("axis") == (1.0, 0.0)
    d_plus, d_minus = line_direction("diagonal"), line_direction("diagonal", -1)
    assert d_plus == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    assert d_minus == pytest.approx((-math.sqrt(0.5), math.sqrt(0.5)))
    xy = np.array([[1.0, 1.0], [1.0, -1.0], [2.0, 0.5]])
    np.testing.assert_allclose(line_offset(xy, (1.0, 0.0)), [1.0, 1.0, 0.5])
    np.testing.assert_allclose(line_offset(xy, d_plus), [0.0, math.sqrt(2), 1.5 / math.sqrt(2)])
    np.testing.assert_allclose(line_offset(xy, d_minus), [math.sqrt(2), 0.0, 2.5 / math.sqrt(2)])
    assert line_direction("all") is None  # every crossing on the punch: no line
    with pytest.raises(ValueError, match="line"):
        line_direction("meridian")


def _frames():
    prof = {
        "x": np.array([0.5, 1.0]),
        "y": np.array([0.0, 0.0]),
        "r": np.array([0.5, 1.0]),
        "shear": np.array([1.0, 3.0]),
        "pin_jointed": np.array([2.0, 7.0]),
    }
    empty = {k: np.array([]) for k in prof}
    return [
        {"penetration": 0.5, "shear_profiles": {"axis": prof, "diagonal": empty}},
        {"penetration": 1.0},  # a frame restored from a checkpoint older than profiles
    ]


def test_the_csv_holds_every_crossing_of_every_level(tmp_path):
    path = write_profiles(tmp_path / "shear_profile.csv", _frames())
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == PROFILE_COLUMNS
    assert rows[1:] == [
        ["0.5", "axis", "0.5", "0.0", "0.5", "1.0", "2.0"],
        ["0.5", "axis", "1.0", "0.0", "1.0", "3.0", "7.0"],
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shear_profile.csv"]
    assert b"\r" not in path.read_bytes()  # "\n" line ends, as history.csv's
    assert path.stat().st_mode & 0o777 == 0o644  # readable by all, as summary.json


def test_no_profile_writes_no_file(tmp_path):
    assert write_profiles(tmp_path / "shear_profile.csv", [{"penetration": 1.0}]) is None
    assert plot_profiles([{"penetration": 1.0}], R, tmp_path / "p.png") is None
    assert not list(tmp_path.iterdir())


def test_the_summary_compares_run_and_net_per_level_and_line():
    (level,) = profile_summary(_frames())
    assert level["penetration"] == 0.5
    axis = level["axis"]
    assert axis["crossings"] == 2
    assert axis["contact_radius"] == 1.0
    assert axis["max_shear"] == 3.0 and axis["max_pin_jointed"] == 7.0
    # differences run − net: −1 and −4
    assert axis["rms_difference"] == pytest.approx(math.sqrt((1 + 16) / 2))
    assert axis["max_difference"] == -4.0
    assert level["diagonal"]["crossings"] == 0
    assert level["diagonal"]["rms_difference"] is None


def test_the_plot_is_written(tmp_path):
    path = plot_profiles(_frames(), R, tmp_path / "shear_profile.png")
    assert path.is_file() and path.stat().st_size > 10_000
