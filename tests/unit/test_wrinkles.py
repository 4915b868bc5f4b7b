"""The wrinkle profile across the flank (post/wrinkles.py) and levels.npz."""

import numpy as np
import pytest

from dolfinx_preform.post.wrinkles import crest_profile, read_levels, write_levels


def _blank(z, h=1 / 6, n=48):
    """Reference and current cyclic corners of an n × n grid of h-cells on [0, n h]², the
    current one lifted by z(X, Y)."""
    g = np.arange(n) * h
    cx, cy = np.meshgrid(g, g, indexing="ij")
    base = np.stack([cx.ravel(), cy.ravel(), 0 * cx.ravel()], axis=1)
    offs = np.array([[0, 0, 0], [h, 0, 0], [h, h, 0], [0, h, 0]])
    X = base[:, None, :] + offs[None]
    x = X.copy()
    x[..., 2] = z(X[..., 0], X[..., 1])
    return X, x


def test_a_sine_on_a_trend_gives_back_its_wavelength_and_amplitude():
    """z = 0.3 − 0.01 (X − 4)² + a sin(2π X/λ): λ = 1 in (6 cells), a = 0.05 in. A cell's
    centre height is the mean of its corners', ½ (sin k X₀ + sin k (X₀ + h)), so the
    cells see a cos(π h/λ) = 0.0433 in; the crests land on cell centres, within h/2 of
    the true ones. The quartic detrend takes up a little of the sine over the window as
    well: measured 0.0476 in (+10 %), so the amplitude is good to about 10 %."""
    lam, a = 1.0, 0.05
    X, x = _blank(lambda X, Y: 0.3 - 0.01 * (X - 4) ** 2 + a * np.sin(2 * np.pi * X / lam))
    p = crest_profile(X, x, y=1.25)
    h = 1 / 6
    assert p["y"] == pytest.approx(1.25, abs=h / 2)
    assert p["spacing"] == pytest.approx(lam, abs=h / 2)
    assert len(p["crests"]) == 6  # crests at 1.25, 2.25, …, 6.25 in (X in (1, 7))
    assert p["amplitude"] == pytest.approx(a * np.cos(np.pi * h / lam), rel=0.15)
    assert p["rms"] > 0


def test_a_smooth_pyramid_has_no_crests():
    """The quartic detrend takes a smooth shape out: nothing is left to call a wave."""
    X, x = _blank(lambda X, Y: 2.0 - 0.12 * (X - 4) ** 2 + 0.002 * (X - 4) ** 4)
    p = crest_profile(X, x, y=2.0)
    assert p["amplitude"] < 1e-9 and p["spacing"] is None


def test_bad_inputs_name_what_is_wrong():
    X, x = _blank(lambda X, Y: 0 * X)
    with pytest.raises(ValueError, match="x_range"):
        crest_profile(X, x, y=1.0, x_range=(5, 2))
    with pytest.raises(ValueError, match="only 0 shells"):
        crest_profile(X, x, y=1.0, x_range=(20, 30))
    with pytest.raises(ValueError, match="corners must be"):
        crest_profile(X[:, :3], x[:, :3], y=1.0)


def test_levels_file_round_trip(tmp_path):
    X, x = _blank(lambda X, Y: 0.1 * X, n=4)
    frames = [
        {"penetration": 0.25, "X": X, "x": x, "values": np.arange(16.0), "wrinkling": np.ones(16)},
        {"penetration": 1.0, "X": X, "x": 2 * x, "values": np.zeros(16)},  # no wrinkling
    ]
    write_levels(tmp_path / "levels.npz", frames)
    z = read_levels(tmp_path)
    assert list(z["penetration"]) == [0.25, 1.0]
    np.testing.assert_array_equal(z["x"][1], 2 * x)
    assert np.isnan(z["wrinkling"][1]).all() and (z["wrinkling"][0] == 1).all()
    with pytest.raises(FileNotFoundError, match="no output levels"):
        read_levels(tmp_path / "missing")


def test_levels_so_far_come_from_the_newest_checkpoint(tmp_path):
    """A run without levels.npz yet (running or killed) is read from the picture frames
    of its newest complete checkpoint (by step number: step-1000000 is newer than
    step-999999; one without meta.json, torn by a kill, is passed over); with
    levels.npz, from that."""
    import pickle

    from dolfinx_preform.checkpoint import CHECKPOINT_DIR, META
    from dolfinx_preform.post.wrinkles import read_levels_so_far

    X, x = _blank(lambda X, Y: 0.1 * X, n=4)
    frame = {"penetration": 0.25, "X": X, "x": x, "values": np.zeros(16)}
    later = [frame, {**frame, "penetration": 1.0}]
    for step, frames, whole in ((999_999, [frame], True), (1_000_000, later, True),
                                (1_000_001, [], False)):  # fmt: skip
        ck = tmp_path / CHECKPOINT_DIR / f"step-{step:06d}"
        ck.mkdir(parents=True)
        (ck / "frames.pkl").write_bytes(pickle.dumps([{"penetration": 0.1}, *frames]))
        if whole:
            (ck / META).write_text("{}")
    lv, source = read_levels_so_far(tmp_path)
    assert source == "step-1000000/frames.pkl"
    assert list(lv["penetration"]) == [0.25, 1.0]  # the frame without corners is left out
    assert np.isnan(lv["wrinkling"][1]).all()
    write_levels(tmp_path / "levels.npz", [frame])
    lv, source = read_levels_so_far(tmp_path)
    assert source == "levels.npz" and list(lv["penetration"]) == [0.25]
    with pytest.raises(FileNotFoundError, match="neither"):
        read_levels_so_far(tmp_path / "empty")
