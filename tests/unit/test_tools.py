"""Rigid tools: signed gaps, normals and curvatures against geometry and finite differences."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dolfinx_preform.exceptions import InputError
from dolfinx_preform.tools import HolderPlate, Plane, Sphere

RHO = 0.1  # holder edge radius (in) used below


def _fd_check(tool, x, load, h=1e-6):
    """Largest error of n = ∇g and H = ∇²g against central differences."""
    g, n, H = tool.gap(x, load)
    eg = eh = 0.0
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        gp, n_p, _ = tool.gap(x + d, load)
        gm, n_m, _ = tool.gap(x - d, load)
        eg = max(eg, np.abs((gp - gm) / (2 * h) - n[:, k]).max())
        eh = max(eh, np.abs((n_p - n_m) / (2 * h) - H[:, :, k]).max())
    return g, n, eg, eh


def _near_edge(rng, m=600):
    """Points around the holder's opening edge x = ±3 (and its corners), |z| < 0.15 in."""
    x = np.column_stack(
        [
            rng.uniform(2.85, 3.3, m) * rng.choice([-1, 1], m),
            rng.uniform(-3.3, 3.3, m),
            rng.uniform(-0.15, 0.15, m),
        ]
    )
    x[: m // 4, 1] = rng.uniform(2.85, 3.3, m // 4)  # around the corner (3, 3)
    return x


@pytest.mark.parametrize("side", [1, -1])
def test_holder_gradient_and_curvature_match_finite_differences(side):
    rng = np.random.default_rng(7)
    plate = HolderPlate(3.0, 5.0, side=side, edge_radius=RHO)
    x = _near_edge(rng)
    g, n, eg, eh = _fd_check(plate, x, 0.0)
    # where contact acts: |g| < ρ/2 (outside the plate's core C, where g is C¹; a state
    # penetrating by ρ is never a converged one); FD step 1e-6 in
    sel = np.abs(g) < RHO / 2
    assert sel.sum() > 100
    g, n, eg, eh = _fd_check(plate, x[sel], 0.0)
    assert eg < 1e-7 and eh < 1e-4, (eg, eh)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)


def test_holder_geometry():
    plate = HolderPlate(3.0, 5.0, side=1, edge_radius=RHO)
    pts = np.array(
        [
            [4.0, 0.0, -0.01],  # under the flat face: gap 0.01, normal −z
            [0.0, 0.0, 0.0],  # centre of the opening: far (distance to the rounded edge)
            [3.0, 0.0, RHO],  # the innermost point of the edge: on the surface
            [3.0 + RHO, 0.0, 0.0],  # where the fillet meets the flat face: on the surface
        ]
    )
    g, n, _ = plate.gap(pts, 0.0)
    assert g[0] == pytest.approx(0.01) and np.allclose(n[0], [0, 0, -1])
    # distance from (0,0,0) to the edge circle centre (3.1, 0, 0.1), minus ρ
    assert g[1] == pytest.approx(np.hypot(3.0 + RHO, RHO) - RHO)
    assert abs(g[2]) < 1e-12 and np.allclose(n[2], [-1, 0, 0])
    assert abs(g[3]) < 1e-12 and np.allclose(n[3], [0, 0, -1])
    lower = HolderPlate(3.0, 5.0, side=-1, edge_radius=RHO)
    gl, nl, _ = lower.gap(pts[:1] * [1, 1, -1], 0.0)  # mirror image
    assert gl[0] == pytest.approx(0.01) and np.allclose(nl[0], [0, 0, 1])


@given(
    st.floats(0.5, 3.0),
    st.floats(-1.0, 3.0),
    st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3),
)
def test_sphere_gap_is_the_distance_to_the_moved_sphere(radius, load, p):
    s = Sphere(radius, (0.1, -0.2, -radius))
    x = np.array([p])
    g, n, H = s.gap(x, load)
    c = np.array([0.1, -0.2, -radius + load])
    r = np.linalg.norm(x[0] - c)
    assert g[0] == pytest.approx(r - radius, abs=1e-12)
    if r > 1e-6:
        assert np.allclose(n[0], (x[0] - c) / r)
        # H n = 0 and H t = t / r on the tangent plane
        assert np.allclose(H[0] @ n[0], 0.0, atol=1e-9)
        assert np.trace(H[0]) == pytest.approx(2.0 / r)


def test_sphere_and_plane_match_finite_differences():
    rng = np.random.default_rng(3)
    x = rng.uniform(-2.5, 2.5, (300, 3))
    for tool, load in ((Sphere(2.0, (0.0, 0.0, -2.0)), 0.7), (Plane((0, 0, 1.0), (1, 1, 1)), 0)):
        _g, _n, eg, eh = _fd_check(tool, x, load)
        assert eg < 1e-7 and eh < 1e-4


#: up to 20 points round the thesis tools: inside and outside the opening, above, between
#: and 0.5 in into the plates
POINTS = st.lists(
    st.tuples(st.floats(-4.5, 4.5), st.floats(-4.5, 4.5), st.floats(-0.5, 0.5)),
    min_size=1,
    max_size=20,
)


@given(
    POINTS,
    st.sampled_from([1, -1]),
    st.floats(-1.0, 3.0),
)
def test_distance_is_the_gap_without_its_derivatives(points, side, load):
    """``Tool.distance`` (the cheap formula the step limiter and the explicit solver use)
    is ``gap``'s g, bit for bit or to rounding, anywhere: outside the plates, on their
    rounded edge, deep inside them (z up to 0.5 in into a plate), around the sphere."""
    x = np.array(points)
    for tool in (
        HolderPlate(3.0, 5.0, side=side, z0=0.01 * side, edge_radius=RHO),
        Sphere(2.0, (0.0, 0.0, -2.0)),
        Plane((0, 0, 1.0), (1, 1, 1)),  # Tool's fallback: gap's g itself
    ):
        np.testing.assert_allclose(
            tool.distance(x, load), tool.gap(x, load)[0], rtol=0, atol=1e-14, err_msg=tool.name
        )


@given(
    POINTS,
    st.sampled_from([1, -1]),
)
def test_holder_gap_over_its_flat_face_is_the_general_formula_to_the_bit(points, side):
    """``HolderPlate.gap`` takes the points over the plate's flat face by a short formula:
    g, the normal and the curvature must be the general formula's bit for bit (the drape's
    Newton path depends on them), on a mix of flat, rim, corner, opening and deep points,
    with a third of them put between the plates beyond the rim."""
    x = np.array(points)
    x[::3, 0] = np.sign(x[::3, 0]) * (3.0 + RHO + np.abs(x[::3, 0]) % 1.0) + (x[::3, 0] == 0)
    x[::3, 2] = 0.01 * side - side * (np.abs(x[::3, 2]) % 0.05)  # short of the plate
    plate = HolderPlate(3.0, 5.0, side=side, z0=0.01 * side, edge_radius=RHO)
    got = plate.gap(x, 0.0)
    want = plate._gap_near_rim(x)
    for a, b, what in zip(got, want, ("g", "normal", "curvature"), strict=True):
        # the bits themselves (assert_array_equal takes -0.0 for +0.0)
        np.testing.assert_array_equal(a.view(np.uint64), b.view(np.uint64), err_msg=what)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Sphere(-1.0, (0, 0, 0)), "tools.punch.radius"),
        (lambda: HolderPlate(3.0, 2.0), "tools.holder.size"),
        (lambda: HolderPlate(0.0, 2.0), "tools.holder.half_opening"),
        (lambda: HolderPlate(3.0, 5.0, edge_radius=0.0), "tools.holder.edge_radius"),
    ],
)
def test_bad_tool_parameters_name_the_field(make, field):
    with pytest.raises(InputError) as e:
        make()
    assert e.value.field == field
