"""Checkerboard geometry: the thesis counts, the no-shared-node rule, the corners."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dolfinx_preform import tags
from dolfinx_preform.exceptions import InputError
from dolfinx_preform.geometry import CheckerboardSpec, checkerboard_arrays


@pytest.mark.parametrize(
    ("length", "width", "quads"),
    # BRIEF §2 / thesis: 16 × 8 in at h = 1/6 in -> 96 × 48 = 4608 shells and 4608
    # trusses; the 8 × 8 in draping blank -> 48 × 48 = 2304 and 2304.
    [(16.0, 8.0, 4608), (8.0, 8.0, 2304)],
)
def test_thesis_counts(length, width, quads):
    cb = checkerboard_arrays(CheckerboardSpec(length, width, 1 / 6))
    assert len(cb.quads) == quads
    assert len(cb.tows) == quads
    assert (cb.tow_family == tags.TOW_PLUS).sum() == quads // 2
    assert (cb.tow_family == tags.TOW_MINUS).sum() == quads // 2
    assert (cb.quad_kind == tags.CROSSING_SHELL).sum() == quads // 2


def _tow_of_node(cb):
    """Map node -> set of (family, tow id) of the tow segments touching it."""
    owners = {}
    for (a, b), fam, tid in zip(cb.tows, cb.tow_family, cb.tow_id, strict=True):
        for n in (a, b):
            owners.setdefault(int(n), set()).add((int(fam), int(tid)))
    return owners


@pytest.mark.parametrize(("nx", "ny"), [(96, 48), (48, 48), (5, 3), (4, 7), (1, 1), (2, 1)])
def test_each_node_on_at_most_one_tow(nx, ny):
    cb = checkerboard_arrays(CheckerboardSpec(nx * 0.5, ny * 0.5, 0.5))
    owners = _tow_of_node(cb)
    assert all(len(s) == 1 for s in owners.values())
    # A node is on no tow exactly when the docstring's corner rule says so.
    on_none = set(range(len(cb.nodes))) - set(owners)
    assert on_none == set(cb.nodes_without_tow.tolist())
    for n in on_none:
        i, j = n % (nx + 1), n // (nx + 1)
        assert (i, j) in {(0, 0), (nx, 0), (0, ny), (nx, ny)}
        black = (i + j) % 2 == 0
        # black corners off the main diagonals' ends, white corners off the anti-diagonals'
        assert ((i, j) in {(0, ny), (nx, 0)}) if black else ((i, j) in {(0, 0), (nx, ny)})


def test_thesis_corners_without_tow():
    # nx = 96, ny = 48 are even: all corners black; (0, 8) and (16, 0) lie on no tow.
    cb = checkerboard_arrays(CheckerboardSpec(16.0, 8.0, 1 / 6))
    np.testing.assert_array_equal(cb.nodes[cb.nodes_without_tow][:, :2], [[16.0, 0.0], [0.0, 8.0]])


def test_tows_are_straight_lines_through_consecutive_segments():
    cb = checkerboard_arrays(CheckerboardSpec(3.0, 2.0, 0.25))
    for fam, sign in ((tags.TOW_PLUS, 1.0), (tags.TOW_MINUS, -1.0)):
        segs = cb.nodes[cb.tows[cb.tow_family == fam]]
        d = segs[:, 1] - segs[:, 0]
        np.testing.assert_allclose(d[:, 0], 0.25)
        np.testing.assert_allclose(d[:, 1], sign * 0.25)
        assert np.all(d[:, 2] == 0.0)


@pytest.mark.parametrize("theta0", [30.0, 45.0, 60.0])
def test_general_fiber_angle_makes_rectangular_cells(theta0):
    hx = 0.2
    hy = hx * math.tan(math.radians(theta0))
    spec = CheckerboardSpec(4 * hx * 5, 6 * hy, hx, theta0)
    cb = checkerboard_arrays(spec)
    assert (spec.nx, spec.ny) == (20, 6)
    d = cb.nodes[cb.tows[:, 1]] - cb.nodes[cb.tows[:, 0]]
    angles = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    np.testing.assert_allclose(np.abs(angles), theta0, atol=1e-9)
    # perpendicular spacing of parallel tows is 2 hx sin θ0 (BRIEF: h√2 for θ0 = 45°)
    assert spec.tow_spacing == pytest.approx(2 * hx * math.sin(math.radians(theta0)))


def test_from_tow_spacing():
    spec = CheckerboardSpec.from_tow_spacing(16.0, 8.0, math.sqrt(2) / 6)
    assert (spec.nx, spec.ny) == (96, 48)
    assert spec.tow_spacing == pytest.approx(0.2357, abs=1e-4)  # BRIEF §2: h√2


def test_a_tow_spacing_that_does_not_fit_is_named_with_spacings_that_do():
    """A spacing whose cell does not divide the blank is reported under ``tow_spacing``
    (not ``cell``, which the caller did not give), with the spacings of the nearest cell
    counts: 0.3 in on 8 in gives 37.7 cells of 0.2121 in; 37 and 38 cells give
    2 sin 45° · 8 / 37 = 0.305776 and 8√2 / 38 = 0.297729 in, and each is accepted."""
    with pytest.raises(InputError) as ei:
        CheckerboardSpec.from_tow_spacing(8.0, 8.0, 0.3)
    assert ei.value.field == "tow_spacing"
    assert "e.g. 0.305776 or 0.297729 in" in ei.value.message
    for n, s in ((37, 0.305776), (38, 0.297729)):
        spec = CheckerboardSpec.from_tow_spacing(8.0, 8.0, 8 * math.sqrt(2) / n)
        assert (spec.nx, spec.tow_spacing) == (n, pytest.approx(s, abs=1e-6))
    # no cell count fits a 30° blank's width (8 / (hx tan 30°) = n√3 is never whole)
    with pytest.raises(InputError) as ei:
        CheckerboardSpec.from_tow_spacing(8.0, 8.0, 0.3, 30.0)
    assert ei.value.field == "tow_spacing" and "e.g." not in ei.value.message


def test_far_edges_are_exact():
    cb = checkerboard_arrays(CheckerboardSpec(16.0, 8.0, 1 / 6))
    assert cb.nodes[:, 0].max() == 16.0
    assert cb.nodes[:, 1].max() == 8.0
    edges = cb.edges
    assert np.all(cb.nodes[edges[tags.CLAMP_LEFT]][..., 0] == 0.0)
    assert np.all(cb.nodes[edges[tags.CLAMP_RIGHT]][..., 0] == 16.0)
    assert np.all(cb.nodes[edges[tags.FREE_BOTTOM]][..., 1] == 0.0)
    assert np.all(cb.nodes[edges[tags.FREE_TOP]][..., 1] == 8.0)
    assert [len(edges[t]) for t in sorted(edges)] == [48, 48, 96, 96]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"length": -16.0}, "length"),
        ({"length": 0.0}, "length"),
        ({"width": float("nan")}, "width"),
        ({"width": "eight"}, "width"),
        ({"cell": -0.1}, "cell"),
        ({"cell": 0.17}, "cell"),  # 16 / 0.17 is not whole
        ({"cell": 32.0}, "cell"),  # larger than the specimen
        ({"fiber_angle": 0.0}, "fiber_angle"),
        ({"fiber_angle": 90.0}, "fiber_angle"),
        ({"fiber_angle": -45.0}, "fiber_angle"),
        ({"fiber_angle": True}, "fiber_angle"),
        ({"cell": 1e-4}, "cell"),  # 160000 × 80000 cells: over MAX_CELLS
    ],
)
def test_bad_spec(kwargs, field):
    args = {"length": 16.0, "width": 8.0, "cell": 1 / 6, "fiber_angle": 45.0} | kwargs
    with pytest.raises(InputError) as e:
        CheckerboardSpec(**args)
    assert e.value.field == field
    assert str(e.value).startswith(f"{field}: ")
    assert "\n" not in str(e.value)


@given(
    nx=st.integers(1, 60),
    ny=st.integers(1, 60),
    h=st.floats(1e-3, 10.0, allow_nan=False),
)
def test_property_valid_grids_build(nx, ny, h):
    spec = CheckerboardSpec(nx * h, ny * h, h)
    assert (spec.nx, spec.ny) == (nx, ny)
    cb = checkerboard_arrays(spec)
    assert len(cb.quads) == nx * ny
    assert len(cb.tows) == 2 * ((nx * ny + 1) // 2)  # quads with i + j even carry two


@given(
    length=st.floats(allow_nan=True, allow_infinity=True),
    cell=st.floats(allow_nan=True, allow_infinity=True),
)
def test_property_bad_numbers_raise_input_error(length, cell):
    try:
        spec = CheckerboardSpec(length, 1.0, cell)
    except InputError as e:
        assert e.field in {"length", "cell"}
    else:
        assert spec.length > 0 and spec.cell > 0 and math.isfinite(spec.length)
        assert spec.nx * spec.cell == pytest.approx(spec.length, rel=1e-8)
