"""Closed-form bias-extension kinematics (post/theory.py)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dolfinx_preform.exceptions import InputError
from dolfinx_preform.geometry import box_strains
from dolfinx_preform.post.theory import (
    box_stretches,
    central_zone_length,
    pin_jointed_half_angle,
    pin_jointed_lock_elongation,
    shear_angle,
    zone_of_shear,
)


def test_brief_check_values():
    # BRIEF §4, 16 × 8 in at ±45°: D = L − W = 8 in, d = elongation · 16 in,
    # cos θ = (D + d) / (√2 D).
    #   10 %: d = 1.6 in, cos θ = 9.6 / 11.314 = 0.84853, θ = 31.95° (BRIEF: 31.9°)
    #   15 %: d = 2.4 in, cos θ = 10.4 / 11.314 = 0.91924, θ = 23.18° (BRIEF: 23.2°)
    assert pin_jointed_half_angle(0.10) == pytest.approx(31.9, abs=0.05)
    assert pin_jointed_half_angle(0.15) == pytest.approx(23.2, abs=0.05)
    assert pin_jointed_half_angle(0.0) == pytest.approx(45.0)


def test_brief_lock_elongation():
    # cos θ = 1  <=>  D + d = √2 D  <=>  d = D (√2 − 1) = 8 · 0.41421 = 3.314 in = 20.71 % of 16 in.
    lock = pin_jointed_lock_elongation(16.0, 8.0)
    assert lock == pytest.approx(8.0 * (math.sqrt(2.0) - 1.0) / 16.0, rel=1e-12)
    assert round(100.0 * lock, 1) == 20.7
    assert pin_jointed_half_angle(lock) == pytest.approx(0.0, abs=1e-3)


@given(
    elongation=st.floats(0.0, 0.2),
    length=st.floats(9.0, 40.0),
    width=st.floats(1.0, 8.0),
)
def test_reduces_to_brief_formula_at_45(elongation, length, width):
    # General θ0: cos θ = cos θ0 (D + d) / D with D = L − W cot θ0; at 45° cot θ0 = 1 and
    # cos 45° = 1/√2, so it is the BRIEF's (D + d) / (√2 D) with D = L − W.
    D, d = length - width, elongation * length
    c = (D + d) / (math.sqrt(2.0) * D)
    theta = pin_jointed_half_angle(elongation, length, width, 45.0)
    if c <= 1.0:
        assert theta == pytest.approx(math.degrees(math.acos(c)), abs=1e-9)
    else:
        assert math.isnan(theta)


@pytest.mark.parametrize("theta0", [20.0, 30.0, 45.0, 60.0])
def test_general_initial_angle(theta0):
    # Zone III on the load axis: L minus the two clamp triangles of height (W/2) cot θ0.
    # A zone III tow segment of length ℓ = D / cos θ0 keeps its length; its axial
    # projection grows to D + d, so cos θ = (D + d) / ℓ.
    L, W = 24.0, 6.0
    t0 = math.radians(theta0)
    D = L - W / math.tan(t0)
    assert central_zone_length(L, W, theta0) == pytest.approx(D)
    ell = D / math.cos(t0)
    lock = pin_jointed_lock_elongation(L, W, theta0)
    assert D + lock * L == pytest.approx(ell)  # straight along the axis at the lock
    for s in (0.0, 0.3, 0.9):
        e = s * lock
        expected = math.degrees(math.acos((D + e * L) / ell))
        assert pin_jointed_half_angle(e, L, W, theta0) == pytest.approx(expected, abs=1e-9)
    assert np.isnan(pin_jointed_half_angle(1.01 * lock, L, W, theta0))


def test_vectorised_and_nan_past_the_lock():
    lock = pin_jointed_lock_elongation(16.0, 8.0)
    e = np.array([[0.0, 0.1, 0.15], [lock, lock + 1e-6, np.nan]])
    theta = pin_jointed_half_angle(e)
    assert theta.shape == e.shape
    for idx in np.ndindex(e.shape):
        scalar = pin_jointed_half_angle(float(e[idx]))
        assert np.isnan(theta[idx]) == np.isnan(scalar)
        if not np.isnan(scalar):
            assert theta[idx] == pytest.approx(scalar)
    assert np.isfinite(theta[1, 0])  # at the lock: θ = 0, not NaN
    assert np.isnan(theta[1, 1]) and np.isnan(theta[1, 2])
    assert np.isnan(pin_jointed_half_angle(0.5))
    assert np.isnan(pin_jointed_half_angle(-0.6))  # d < −D: the centre would turn inside out
    # monotonic: scissoring only closes the angle
    assert np.all(np.diff(pin_jointed_half_angle(np.linspace(0.0, lock, 50))) < 0.0)


def test_pin_jointed_box_stretch_is_the_zone_strain():
    # The crossing boxes of zone III stretch along the axis by (D + d) / D.
    e = np.linspace(0.0, 0.2, 11)
    lam_l, lam_w = box_stretches(pin_jointed_half_angle(e))
    assert lam_l == pytest.approx((8.0 + 16.0 * e) / 8.0)
    assert np.all(lam_w <= 1.0)


@pytest.mark.parametrize(("length", "width", "field"), [(8.0, 8.0, "length"), (0.0, 8.0, "length")])
def test_no_central_zone_is_an_input_error(length, width, field):
    with pytest.raises(InputError) as e:
        pin_jointed_lock_elongation(length, width)
    assert e.value.field == field


def test_box_stretches():
    lam_l, lam_w = box_stretches(45.0)
    assert lam_l == pytest.approx(1.0) and lam_w == pytest.approx(1.0)
    angles = np.array([[40.0, 30.0], [26.8, np.nan]])
    lam_l, lam_w = box_stretches(angles)
    assert lam_l.shape == angles.shape and np.isnan(lam_w[1, 1])
    for a in (40.0, 30.0, 26.8, 18.5):
        ref = box_strains(a)  # the scalar version in geometry/jamming.py
        ll, lw = box_stretches(a)
        assert ll == pytest.approx(1.0 + ref["eng_length"])
        assert lw == pytest.approx(1.0 + ref["eng_width"])
    # BRIEF §3: stage 2 starts at ln(W/W0) = −0.45, i.e. near 26.8° half angle.
    assert math.log(box_stretches(26.8)[1]) == pytest.approx(-0.45, abs=1e-3)
    # other initial angles: identity at θ0
    assert box_stretches(30.0, 30.0) == pytest.approx((1.0, 1.0))


def test_shear_angle():
    assert shear_angle(90.0) == pytest.approx(0.0)
    assert shear_angle(np.array([90.0, 60.0, np.nan])) == pytest.approx(
        [0.0, 30.0, np.nan], nan_ok=True
    )
    assert shear_angle(60.0, initial_half_angle=30.0) == pytest.approx(0.0)


def test_zone_of_shear_thresholds():
    g3 = 20.0
    gamma = np.array([np.nan, 0.0, -2.0, 4.9, 5.0, 10.0, 14.9, 15.0, 20.0, 26.0])
    expected = [0, 1, 1, 1, 2, 2, 2, 3, 3, 3]
    zone = zone_of_shear(gamma, g3)
    assert zone.dtype.kind == "i"
    assert zone.tolist() == expected
    assert int(zone_of_shear(10.0, g3)) == 2
    assert zone_of_shear(gamma.reshape(2, 5), g3).shape == (2, 5)


def test_zone_of_shear_on_a_synthetic_specimen():
    # Ideal zones with ±20 % scatter of γ_III around each zone's value: all recovered.
    rng = np.random.default_rng(0)
    g3 = 35.0
    truth = rng.integers(0, 4, size=500)
    ideal = np.array([np.nan, 0.0, 0.5 * g3, g3])[truth]
    gamma = ideal + rng.uniform(-0.2, 0.2, size=truth.size) * g3
    assert np.array_equal(zone_of_shear(gamma, g3), truth)


@pytest.mark.parametrize("g3", [0.0, -5.0, float("nan"), float("inf")])
def test_zone_of_shear_needs_a_sheared_centre(g3):
    with pytest.raises(InputError) as e:
        zone_of_shear([1.0, 2.0], g3)
    assert e.value.field == "central_shear_angle"


def test_pin_jointed_net_on_a_sphere_is_inextensible_and_sheared_off_the_generators():
    from dolfinx_preform.post.theory import pin_jointed_net_on_sphere

    R, a = 2.0, 0.1
    ij, P, shear = pin_jointed_net_on_sphere(R, a, 30)
    assert np.allclose(np.linalg.norm(P, axis=1), R)  # on the sphere
    where = {tuple(k): m for m, k in enumerate(ij)}
    for (i, j), m in where.items():  # every tow segment keeps its length
        for nb in ((i + 1, j), (i, j + 1)):
            if nb in where:
                assert np.linalg.norm(P[where[nb]] - P[m]) == pytest.approx(a, rel=1e-9)
    axis = [where[(k, -k)] for k in range(0, 16) if (k, -k) in where]
    s = shear[axis]
    assert s[0] < 0.1 and np.all(np.diff(s) > 0)  # grows away from the pole along x
    # the four quadrants are mirror images (the net's own symmetry)
    assert shear[where[(10, -10)]] == pytest.approx(shear[where[(-10, 10)]], rel=1e-9)
    assert shear[where[(10, 10)]] == pytest.approx(shear[where[(10, -10)]], rel=1e-9)


@pytest.mark.parametrize("d", [0.05, 0.7, 1.3, 2.0, 2.5])
def test_diagonal_tow_drawin_is_the_shortest_taut_path_over_punch_and_edge(d):
    """The closed form against a brute-force search: over a grid of the points where the
    tow leaves the punch (angle φ₁ from the pole) and meets the plate's rounded edge
    (angle φ₂ round it), the shortest path R φ₁ + |T₁ − T₂| + ρ φ₂ whose straight part
    enters neither the punch nor the plate; the excess over s_c + ρ. The length is
    stationary at the tangent, so the grid's error is second order (2e-3 rad, then 2e-5)."""
    from dolfinx_preform.post.theory import diagonal_tow_drawin

    R, a, rho = 2.0, 3.0, 0.1
    sc = np.sqrt(2.0) * a
    c1, c2 = np.array([0.0, d - R]), np.array([sc + rho, rho])
    exact = diagonal_tow_drawin(d, R, a, rho)

    def search(r1, r2):
        p1, p2 = r1[:, None], r2[None, :]
        t1 = np.stack(np.broadcast_arrays(R * np.sin(p1), d - R + R * np.cos(p1)), -1)
        t2 = np.stack(np.broadcast_arrays(sc + rho - rho * np.sin(p2), rho - rho * np.cos(p2)), -1)

        def dist(c):  # distance from c to each segment T1 T2
            e = t2 - t1
            s = np.clip(np.einsum("...i,...i", c - t1, e) / np.einsum("...i,...i", e, e), 0, 1)
            return np.linalg.norm(t1 + s[..., None] * e - c, axis=-1)

        ok = (dist(c1) >= R - 1e-12) & (dist(c2) >= rho - 1e-12)
        length = R * p1 + np.linalg.norm(t2 - t1, axis=-1) + rho * p2 - (sc + rho)
        length = np.where(ok, length, np.inf)
        i, j = np.unravel_index(np.argmin(length), length.shape)
        return length[i, j], r1[i], r2[j]

    coarse = np.arange(0.0, np.pi / 2, 2e-3)
    _l, q1, q2 = search(coarse, coarse)  # then 2e-5 rad round the coarse best
    fine = np.arange(-4e-3, 4e-3, 2e-5)
    length, _q1, _q2 = search(q1 + fine, np.maximum(q2 + fine, 0.0))
    assert exact == pytest.approx(length, rel=1e-6, abs=1e-10)


def test_diagonal_tow_drawin_without_an_edge_radius_is_the_point_tangent():
    """ρ → 0: the tow runs from the punch's tangent straight to the opening's corner."""
    from dolfinx_preform.post.theory import diagonal_tow_drawin

    R, d, s = 2.0, 2.5, 3.0 * np.sqrt(2.0)
    c = np.hypot(s, d - R)  # the corner's distance from the sphere's centre
    beta = np.arctan2(s, R - d)  # its angle from the pole direction
    point = R * (beta - np.arccos(R / c)) + np.sqrt(c * c - R * R) - s
    assert diagonal_tow_drawin(d, R, 3.0, 1e-9) == pytest.approx(point, rel=1e-6)
    assert diagonal_tow_drawin(1e-6, R, 3.0, 0.1) < 1e-9  # nothing drawn in at the start


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"penetration": -0.1}, "penetration"),
        ({"penetration": 5.0, "punch_radius": 5.0}, "penetration"),
        ({"penetration": 1.0, "edge_radius": 0.0}, "edge_radius"),
        ({"penetration": 1.0, "punch_radius": float("nan")}, "punch_radius"),
    ],
)
def test_diagonal_tow_drawin_checks_its_inputs(kw, field):
    from dolfinx_preform.post.theory import diagonal_tow_drawin

    with pytest.raises(InputError) as e:
        diagonal_tow_drawin(**kw)
    assert e.value.field == field
