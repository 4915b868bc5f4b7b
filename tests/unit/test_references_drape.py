"""The drape comparison (dolfinx_preform.references_drape) on synthetic curves and shapes."""

import math

import numpy as np
import pytest

from dolfinx_preform.references_drape import (
    SHAPE_TOLERANCE,
    compare_drape,
    node_table,
    read_shape,
    shape_path,
)


def _reference(d_end=0.2, n=40, scale=1.0):
    d = np.linspace(d_end / n, d_end, n)
    lo = np.concatenate([[0.0], d[:-1]])
    # the mean over each interval of F = c d³: c (d⁴ − lo⁴) / (4 (d − lo))
    mean = scale * (d**4 - lo**4) / (4 * (d - lo))
    return {"penetration": d, "mean_punch_force": mean, "pole_half_angle": np.full(n, 45.0)}


def _run(d_end=0.2, n=80, scale=1.0, angle=45.0):
    d = np.linspace(d_end / n, d_end, n)
    return [{"penetration": x, "punch_force": scale * x**3, "pole_half_angle": angle} for x in d]


def test_the_same_curve_compares_to_the_interpolation_error():
    c = compare_drape(_run(), _reference())
    # midpoint of a cubic against its interval mean and linear interpolation: O(h²)
    assert c.force_rel_l2 < 2e-3
    assert c.angle_max_diff == pytest.approx(0.0, abs=1e-12)
    assert c.common_end == pytest.approx(0.2)
    assert c.points == 40


def test_a_force_five_percent_high_fails_the_issue_tolerance():
    c = compare_drape(_run(scale=1.05), _reference())
    assert c.force_rel_l2 == pytest.approx(0.05, abs=3e-3)
    assert compare_drape(_run(angle=45.7), _reference()).angle_max_diff == pytest.approx(0.7)


def test_the_common_range_is_the_shorter_run():
    c = compare_drape(_run(d_end=0.1, n=40), _reference())
    assert c.common_end == pytest.approx(0.1)
    assert c.points == 20
    assert math.isinf(compare_drape(_run(scale=0.0), _reference(scale=0.0)).force_rel_l2)


def test_shape_distance_is_relative_to_the_penetration(tmp_path):
    rng = np.random.default_rng(0)
    X = np.array([[x, y, 0.0] for x in range(3) for y in range(3)], float)
    u = rng.normal(size=(9, 3)) * 0.01
    perm = rng.permutation(9)
    key, uu = node_table(X[perm], u[perm])
    key0, u0 = node_table(X, u)
    assert np.array_equal(key, key0) and np.array_equal(uu, u0)  # order-independent
    shifted = u0.copy()
    shifted[4] += [0.0, 0.0, 0.003]  # one node 0.003 in off at 0.1 in: 3 %
    c = compare_drape(_run(), _reference(), {0.1: (key0, shifted)}, {0.1: (key0, u0)})
    assert c.shape[0.1] == pytest.approx(0.03)
    assert c.shape_max > SHAPE_TOLERANCE
    # the shape file round trip
    p = tmp_path / "r.csv"
    lines = ["# header", "penetration,x,y,ux,uy,uz"]
    for (x, y), w in zip(key0, u0, strict=True):
        lines.append(",".join(repr(float(v)) for v in (0.1, x, y, *w)))
    shape_path(p).write_text("\n".join(lines) + "\n")
    back = read_shape(shape_path(p))
    assert list(back) == [0.1]
    np.testing.assert_array_equal(back[0.1][1], u0)
