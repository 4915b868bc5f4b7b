"""Result pictures (post/plots.py): each writes a real, non-blank PNG atomically."""

import numpy as np
import pytest
from matplotlib import image

from dolfinx_preform import tags
from dolfinx_preform.exceptions import InputError
from dolfinx_preform.post.plots import (
    plot_center_angle,
    plot_deformed,
    plot_deformed_series,
    plot_force_elongation,
    plot_study,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def check_png(path, expected):
    assert path == expected and path.is_file()
    with open(path, "rb") as f:
        assert f.read(8) == PNG_SIGNATURE
    pixels = image.imread(path)
    assert pixels.ndim == 3 and min(pixels.shape[:2]) > 100
    assert float(pixels[..., :3].var()) > 1e-3  # not blank
    # written atomically: no temporary file left beside it
    assert [p.name for p in path.parent.iterdir() if p.name.startswith(".")] == []


def history(n=11, nan_at=()):
    e = np.linspace(0.0, 0.25, n)
    h = {
        "elongation": e,
        "force": 40.0 * e**2,
        "center_half_angle": np.maximum(45.0 - 120.0 * e, 17.0),
    }
    for k in nan_at:
        h["force"][k] = np.nan
        h["center_half_angle"][k] = np.nan
    return h


def tiny_mesh():
    """2 × 2 quads of 1 in: quads (0,0) and (1,1) carry both diagonals (checkerboard)."""
    x, y = np.meshgrid(np.arange(3.0), np.arange(3.0))
    nodes = np.column_stack([x.ravel(), y.ravel(), np.zeros(9)])

    def nid(i, j):
        return 3 * j + i

    quads = np.array(
        [
            [nid(i, j), nid(i + 1, j), nid(i + 1, j + 1), nid(i, j + 1)]
            for j in (0, 1)
            for i in (0, 1)
        ]
    )
    tows = np.array(
        [
            [nid(0, 0), nid(1, 1)],
            [nid(1, 1), nid(2, 2)],
            [nid(0, 1), nid(1, 0)],
            [nid(1, 2), nid(2, 1)],
        ]
    )
    family = np.array([tags.TOW_PLUS, tags.TOW_PLUS, tags.TOW_MINUS, tags.TOW_MINUS])
    values = np.array([40.0, np.nan, np.nan, 32.0])  # plain shells: no crossing
    return nodes, quads, tows, family, values


def stretched(nodes, e):
    """A bias-like shape: longer along x, waisted in the middle."""
    xy = nodes[:, :2].copy()
    waist = 1.0 - 2.0 * e * np.sin(np.pi * xy[:, 0] / 2.0)
    xy[:, 1] = 1.0 + (xy[:, 1] - 1.0) * waist
    xy[:, 0] *= 1.0 + e
    return xy


def test_force_elongation(tmp_path):
    out = tmp_path / "force.png"
    check_png(plot_force_elongation(history(), out, title="bias extension"), out)


def test_force_elongation_with_references_and_nan(tmp_path):
    h = history(nan_at=(3,))
    e = np.linspace(0.0, 0.3, 7)
    ref = {
        "explicit": {"elongation": e, "force": 35.0 * e**2},
        "experiment": np.column_stack([e, 45.0 * e**2]),
    }
    out = tmp_path / "sub" / "force.png"  # parent made on the way
    check_png(plot_force_elongation(h, out, reference=ref), out)
    out2 = tmp_path / "empty_ref.png"
    check_png(plot_force_elongation(h, out2, reference={}), out2)


def test_force_elongation_bad_inputs(tmp_path):
    with pytest.raises(InputError) as e:
        plot_force_elongation({"elongation": [0.0, 0.1]}, tmp_path / "x.png")
    assert e.value.field == "history"
    with pytest.raises(InputError):
        plot_force_elongation({"elongation": [0.0, 0.1], "force": [0.0]}, tmp_path / "x.png")
    with pytest.raises(InputError) as e:
        plot_force_elongation(history(), tmp_path / "x.png", reference={"bad": np.zeros(3)})
    assert "bad" in e.value.field
    assert not (tmp_path / "x.png").exists()


def test_center_angle(tmp_path):
    out = tmp_path / "angle.png"
    path = plot_center_angle(
        history(nan_at=(2,)), out, title="centre", jamming_half_angles=(26.8, 18.5)
    )
    check_png(path, out)


def test_center_angle_other_specimen_and_all_nan(tmp_path):
    h = history()
    h["center_half_angle"] = np.full_like(h["elongation"], np.nan)
    out = tmp_path / "angle30.png"
    check_png(plot_center_angle(h, out, length=24.0, width=6.0, initial_half_angle=30.0), out)


def test_overwrites_an_existing_picture(tmp_path):
    out = tmp_path / "force.png"
    out.write_bytes(b"old")
    check_png(plot_force_elongation(history(), out), out)


def test_deformed_tiny_mesh(tmp_path):
    nodes, quads, tows, family, values = tiny_mesh()
    out = tmp_path / "deformed.png"
    path = plot_deformed(
        stretched(nodes, 0.2),
        quads,
        values,
        out,
        tows=tows,
        tow_family=family,
        label="half fiber angle (deg)",
        title="20 % elongation",
        undeformed_xy=nodes,
    )
    check_png(path, out)
    # both kinds of cell are there: the NaN grey and viridis' top colour for the 40° cell
    rgb = np.round(image.imread(path)[..., :3] * 255).astype(np.int64)
    codes = set(np.unique(rgb[..., 0] * 65536 + rgb[..., 1] * 256 + rgb[..., 2]).tolist())
    assert 0xD9D9D9 in codes
    assert 0xFDE725 in codes  # viridis(1.0)


def test_deformed_variants(tmp_path):
    nodes, quads, tows, _, values = tiny_mesh()
    # 3-D coordinates, tows without families, fixed colour range
    out = tmp_path / "a.png"
    check_png(plot_deformed(nodes, quads, values, out, tows=tows, vmin=0.0, vmax=45.0), out)
    # every value NaN, no tows, a tall colour map range by default
    out = tmp_path / "b.png"
    check_png(plot_deformed(nodes[:, :2], quads, np.full(4, np.nan), out, cmap="magma"), out)


def test_deformed_bad_inputs(tmp_path):
    nodes, quads, _, family, values = tiny_mesh()
    with pytest.raises(InputError) as e:
        plot_deformed(nodes, quads, values[:3], tmp_path / "x.png")
    assert e.value.field == "values"
    with pytest.raises(InputError) as e:
        plot_deformed(nodes, quads + 5, values, tmp_path / "x.png")
    assert e.value.field == "quads"
    with pytest.raises(InputError) as e:
        plot_deformed(nodes, quads, values, tmp_path / "x.png", tow_family=family)
    assert e.value.field == "tow_family"
    assert list(tmp_path.iterdir()) == []


def test_deformed_series(tmp_path):
    nodes, quads, tows, family, values = tiny_mesh()
    frames = [
        {"nodes_xy": stretched(nodes, e), "values": values - 60.0 * e, "elongation": e}
        for e in (0.10, 0.15, 0.20, 0.25)
    ]
    out = tmp_path / "series.png"
    path = plot_deformed_series(
        frames,
        out,
        quads=quads,
        tows=tows,
        tow_family=family,
        label="half fiber angle (deg)",
        title="bias extension",
        undeformed_xy=nodes,
    )
    check_png(path, out)
    # an odd count leaves a hidden panel; one frame alone is one panel
    out3 = tmp_path / "three.png"
    check_png(plot_deformed_series(frames[:3], out3, quads=quads), out3)
    out1 = tmp_path / "one.png"
    check_png(plot_deformed_series(frames[:1], out1, quads=quads, ncols=3), out1)


def test_deformed_series_bad_inputs(tmp_path):
    nodes, quads, _, _, values = tiny_mesh()
    with pytest.raises(InputError) as e:
        plot_deformed_series([], tmp_path / "x.png", quads=quads)
    assert e.value.field == "frames"
    frames = [
        {"nodes_xy": nodes, "values": values, "elongation": 0.0},
        {"nodes_xy": nodes[:5], "values": values, "elongation": 0.1},
    ]
    with pytest.raises(InputError) as e:
        plot_deformed_series(frames, tmp_path / "x.png", quads=quads)
    assert "frames[1]" in e.value.field


def test_study(tmp_path):
    runs = {f"{n} steps": history(n, nan_at=(1,)) for n in (6, 11, 101)}
    out = tmp_path / "study.png"
    check_png(plot_study(runs, out, title="load-step study"), out)
    out2 = tmp_path / "angle_study.png"
    check_png(plot_study(runs, out2, y="center_half_angle", ylabel="θ (deg)"), out2)


def test_study_empty_and_unknown_keys(tmp_path):
    out = tmp_path / "empty.png"
    check_png(plot_study({}, out), out)
    runs = {"a": {"load": [0.0, 1.0, 2.0], "work": [0.0, 0.5, 2.0]}}
    out2 = tmp_path / "custom.png"
    check_png(plot_study(runs, out2, x="load", y="work"), out2)
    with pytest.raises(InputError) as e:
        plot_study(runs, tmp_path / "x.png", x="elongation")
    assert e.value.field == "histories['a']"
