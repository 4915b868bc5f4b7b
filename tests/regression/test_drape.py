"""The hemisphere drape (issue 4) on a reduced blank: symmetry, physics sanity, outputs,
serial == parallel. The thesis-size run is ``benchmarks/drape.py``."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_preform import compat
from dolfinx_preform.api import Run
from dolfinx_preform.cases.drape import HISTORY_COLUMNS, Drape
from dolfinx_preform.cases.registry import resolve_case
from dolfinx_preform.cli import main
from dolfinx_preform.config import load_case
from dolfinx_preform.post.wrinkles import read_levels
from dolfinx_preform.results import read_history

REPO = Path(__file__).resolve().parents[2]

#: The reduced drape of CI: cell 1/2 in (256 + 256 elements), the punch to 0.2 in.
REDUCED = {"mesh.cell": "0.5", "loading.max_penetration": "0.2", "loading.output_levels": "[0.1]"}
#: The symmetry left free (the default imposes it on a square implicit blank): the tests
#: of what the unforced equations do.
FREE = {"solver.impose_symmetry": "false"}
#: A tow angle other than 45° that fits the reduced blank: tan θ = 1/2, so the cells are
#: 0.5 × 0.25 in and divide 8 in both ways.
ATAN_HALF = "26.56505117707799"


def _case(**extra):
    sets = {**REDUCED, **extra}
    return load_case("drape", overrides=[f"{k}={v}" for k, v in sets.items()])


@pytest.fixture(scope="module")
def reduced():
    run = Drape(_case(**FREE), MPI.COMM_WORLD)
    outcome = run.run()
    X, u = run.gathered_nodes()
    return run, outcome, X, u


def test_reduced_drape_converges_and_is_physical(reduced):
    _run, outcome, _X, u = reduced
    assert outcome.status == "completed", outcome.reason
    h = outcome.history
    assert h[-1]["penetration"] == pytest.approx(0.2)
    # every attempt that was not accepted is counted under its reason
    assert sum(outcome.rejections.values()) == outcome.attempts - outcome.steps
    assert all("after N iterations" in k or "Newton" not in k for k in outcome.rejections)
    assert all(r["min_jacobian"] > 0 for r in h)  # every quad convex
    assert all(r["max_tow_strain"] < 1e-3 for r in h)  # issue 4: no tow strains > 1e-3
    assert all(r["max_tool_penetration"] < 0.016 for r in h)  # below the tow thickness
    assert all(abs(r["pole_half_angle"] - 45.0) < 0.5 for r in h)  # tows at the pole ±1°
    assert all(r["punch_force"] > 0 for r in h[1:])
    # the blank is drawn in and lifted by the punch: the pole rises with it
    assert h[-1]["drawin_edge"] > 0
    assert u[:, 2].max() == pytest.approx(0.2, abs=1e-3)


def test_reduced_drape_keeps_the_checkerboard_symmetries(reduced):
    """The two diagonal mirrors and the 180° rotation about the punch axis map the
    discrete checkerboard (tows and node colours) onto itself: the solution keeps them to
    1e-6 relative (issue 4). The x and y mirrors do not (they swap the tow families)."""
    run = reduced[0]
    errs = run.symmetry_errors()
    exact = ("diagonal_mirror", "antidiagonal_mirror", "rotation_180")
    assert max(errs[k] for k in exact) < 1e-6, errs
    assert errs["x_mirror"] > 1e-6  # the check can fail: the approximate ones break it


@pytest.mark.parametrize("symmetry", ["imposed", "free"])
def test_serial_and_parallel_drape_histories_agree(symmetry):
    """The same history on COMM_SELF and on COMM_WORLD (1e-8 relative), with the
    symmetry imposed (the default) and free."""
    sets = {"loading.max_penetration": "0.1", "loading.output_levels": "[0.05]"}
    case = _case(**sets, **(FREE if symmetry == "free" else {}))
    assert case.solver.impose_symmetry is (symmetry == "imposed")
    runs = {
        name: Drape(case, comm).run()
        for name, comm in (("self", MPI.COMM_SELF), ("world", MPI.COMM_WORLD))
    }
    a, b = runs["self"], runs["world"]
    assert a.status == b.status == "completed"
    assert a.steps == b.steps
    for col in ("punch_force", "pole_half_angle", "max_shear_angle", "drawin_edge"):
        x = np.array([r[col] for r in a.history])
        y = np.array([r[col] for r in b.history])
        # punch forces ~1e-4 lbf: absolute floor 1e-12 lbf
        np.testing.assert_allclose(y, x, rtol=1e-8, atol=1e-12, err_msg=col)


def test_preform_run_drape_writes_its_results(shared_tmp):
    out = shared_tmp / "drape"
    sets = [a for k, v in REDUCED.items() for a in ("--set", f"{k}={v}")]
    rc = main(["run", "drape", "--out", str(out), "--quiet", *sets])
    assert rc == 0
    hist = read_history(out / "history.csv")
    assert list(hist) == HISTORY_COLUMNS
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["parameters"]["solver"]["impose_symmetry"] is True  # the default here
    assert summary["penetration_below_tow_thickness"] is True
    assert summary["units"]["force"] == "lbf"
    # imposed, so exact to rounding (the free run's 1e-6: the symmetry test above)
    exact = ("diagonal_mirror", "antidiagonal_mirror", "rotation_180")
    assert max(summary["symmetry_errors"][k] for k in exact) < 1e-12
    assert summary["max_wrinkling"] == pytest.approx(max(hist["wrinkling"]))
    assert summary["edge_entered_opening_at"] is None  # the margin stays > 0.99 in to 0.2 in
    assert min(hist["holder_margin"]) > 0.99
    # the cut-back steps by reason: one per attempt that was not a step
    rejected = summary["rejected_steps"]
    assert sum(rejected.values()) == summary["attempts"] - summary["steps"]
    assert all(isinstance(k, str) and v > 0 for k, v in rejected.items())
    assert summary["scaled_newton_updates"] == 0  # solver.contact_step_limit is off
    # serially the first quarter; at two ranks the one they share (partition-dependent)
    assert summary["fundamental_quarter"] in ((0,) if MPI.COMM_WORLD.size == 1 else range(4))
    drawin = summary["drawin"]
    assert drawin["edge_midpoints"] == pytest.approx(hist["drawin_edge"][-1])
    assert drawin["corners_on_tows"] == pytest.approx(hist["drawin_corner_tow"][-1])
    # 0.2 in: the inextensible tow's corner draw-in (theory.diagonal_tow_drawin) is 0.0046 in
    assert drawin["corners_on_tows_kinematic"] == pytest.approx(0.0046377, rel=1e-4)
    for name in ("case.toml", "curves.png", "drape.png", "shear_map.png", "wrinkling_map.png"):
        assert (Path(out) / name).is_file(), name
    # the state at the output levels (0.1 and 0.2 in), for post-processing
    levels = read_levels(out)
    assert list(levels["penetration"]) == pytest.approx([0.1, 0.2])
    assert levels["x"].shape == (2, summary["mesh"]["shells"], 4, 3)
    # the pole (the top of the deformed blank) rises with the punch
    assert levels["x"][-1][..., 2].max() == pytest.approx(0.2, abs=1e-3)
    assert np.nanmax(levels["wrinkling"][-1]) == pytest.approx(hist["wrinkling"][-1])


#: The drape demo's case (the faster thesis command: clamped at 0.05 psi, friction 0.3,
#: tows in compression, D = 3.4e-6 lbf·in, the symmetry eliminated) at cell 1/4 in to
#: 1.0 in, output at 0.5 in: about 1 s of load loop, and crossings on the punch past the
#: pole's ring along the axis.
PROFILED = [
    "mesh.cell=0.25",
    "loading.max_penetration=1.0",
    "loading.output_levels=[0.5]",
    "output.fields=false",
    "output.checkpoint_every=0",
]


def test_the_drape_reports_its_shear_on_the_punch_against_the_pin_jointed_net(shared_tmp):
    """``shear_profile.csv`` (and ``.png``, and ``summary.json``'s
    ``shear_vs_pin_jointed``): the crossings on the punch along the blank's x axis and
    diagonal, and all of them, at each output level, against the pin-jointed net on a sphere of the
    punch's radius; the same at two ranks as serially."""
    from dolfinx_preform.post.shear_profile import (
        LINES,
        PROFILE_COLUMNS,
        net_shear,
        profile_summary,
    )

    config = REPO / "demos" / "drape_clamped.toml"
    out = shared_tmp / "profiled"
    sets = [a for kv in PROFILED for a in ("--set", kv)]
    assert main(["run", "drape", "--config", str(config), "--out", str(out), "--quiet", *sets]) == 0
    assert (out / "shear_profile.png").is_file()
    with open(out / "shear_profile.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == PROFILE_COLUMNS
    d = {k: np.array([r[i] for r in rows[1:]]) for i, k in enumerate(PROFILE_COLUMNS)}
    num = {k: d[k].astype(float) for k in PROFILE_COLUMNS if k != "line"}
    assert set(num["penetration"]) == {0.5, 1.0}
    xy = np.stack([num["x"], num["y"]], axis=1)
    np.testing.assert_allclose(num["r"], np.linalg.norm(xy, axis=1), rtol=1e-14)
    np.testing.assert_allclose(num["pin_jointed"], net_shear(2.0, xy), rtol=1e-12)
    last = num["penetration"] == 1.0
    axis, diagonal = last & (d["line"] == "axis"), last & (d["line"] == "diagonal")
    # at 1.0 in the axis has crossings on the punch past the four round the pole
    assert num["r"][axis].max() > 0.6 and num["shear"][axis].max() > 1.0
    # the symmetry is imposed: a crossing on the diagonal is its own mirror image, so its
    # tows stay at 90°; the 180° rotation pairs (x, y) with (−x, −y) at the same shear
    assert np.abs(num["shear"][diagonal]).max() < 1e-9
    for line in LINES:
        sel = last & (d["line"] == line)
        p, s = np.round(xy[sel], 9), num["shear"][sel]
        for k in range(len(s)):  # the image (−x, −y) of each crossing is on the line too
            (image,) = np.flatnonzero((p == -p[k]).all(axis=1))
            assert s[image] == pytest.approx(s[k], abs=1e-9)
    # on the punch the blank follows the net: measured here 0.32 and 0.50° below it at
    # r = 0.40 and 0.64 in (0.44° at 0.40 in at 0.5 in; within 0.32° up to 11° of shear
    # on the thesis mesh to 2.25 in, README); 1° is the bound of this coarse mesh
    np.testing.assert_allclose(num["shear"][axis], num["pin_jointed"][axis], atol=1.0)
    # "all" holds every crossing on the punch: those of both lines, and more
    on_all = {tuple(p) for p in np.round(xy[last & (d["line"] == "all")], 9)}
    assert {tuple(p) for p in np.round(xy[axis | diagonal], 9)} < on_all
    summary = json.loads((out / "summary.json").read_text())
    keys = ("x", "y", "r", "shear", "pin_jointed")
    frames = []
    for level in (0.5, 1.0):
        at = {ln: (num["penetration"] == level) & (d["line"] == ln) for ln in LINES}
        profiles = {ln: {k: num[k][sel] for k in keys} for ln, sel in at.items()}
        frames.append({"penetration": level, "shear_profiles": profiles})
    assert summary["shear_vs_pin_jointed"] == profile_summary(frames)
    # the Python API reads the same profiles back
    api_profiles = Run(out).shear_profiles
    assert sorted(api_profiles) == [0.5, 1.0]
    for frame in frames:
        for line, prof in frame["shear_profiles"].items():
            for k in keys:
                np.testing.assert_array_equal(api_profiles[frame["penetration"]][line][k], prof[k])
    # serially the same crossings and shear (at two ranks: gathered from both)
    case = resolve_case("drape", config=config, overrides=PROFILED)
    run = Drape(case, MPI.COMM_SELF)
    assert run.run().status == "completed"
    run.measures()
    own = run.shear_profiles()
    for line in LINES:
        sel = last & (d["line"] == line)
        np.testing.assert_allclose(own[line]["x"], num["x"][sel], rtol=0, atol=1e-12)
        np.testing.assert_allclose(own[line]["shear"], num["shear"][sel], rtol=1e-7, atol=1e-9)


def test_the_diagonal_profile_follows_the_tow_through_the_pole():
    """The diagonal profile runs along the tow through the pole: x = y on the square
    blank, x = −y on an 8 × 7.5 in blank at cell 1/4 in, whose pole node carries the
    other colour (nx/2 + ny/2 = 31 odd); the crossings lie on it there, and a blank whose
    tows do not cross at 90° gets no profile."""
    from dolfinx_preform.post.shear_profile import line_direction, line_offset

    for width, sign in (("8.0", 1), ("7.5", -1)):
        case = _case(**{"mesh.cell": "0.25", "mesh.width": width, **FREE})
        run = Drape(case, MPI.COMM_WORLD)
        assert run._diagonal_sign == sign, width
        mesh = run.preform.membrane
        n = mesh.topology.index_map(2).size_local
        X = mesh.geometry.x[compat.geometry_dofmap(mesh)].mean(axis=1)[:n, :2] - run.center
        on = line_offset(X[run._crossing], line_direction("diagonal", sign)) < 1e-9
        assert MPI.COMM_WORLD.allreduce(int(on.sum())) >= 8, width  # the check can fail
    skew = Drape(_case(**{"mesh.fiber_angle": ATAN_HALF, **FREE}), MPI.COMM_WORLD)
    assert skew.shear_profiles() is None


def test_restart_of_a_drape_without_a_checkpoint_is_refused(shared_tmp):
    """--restart into a directory with no drape checkpoint is a bad input (the restart
    itself: ``test_restart_drape_explicit.py``)."""
    out = shared_tmp / "drape-restart"
    rc = main(["run", "drape", "--out", str(out), "--restart", "--quiet"])
    assert rc == 2
    assert not (out / "history.csv").exists()


def test_holder_margin_measures_the_blank_edge_against_the_opening(reduced):
    """The blank's edge starts 1 in under the plates (8 in blank, 6 in opening) and is
    drawn in by the punch: the margin is at most 1 in minus the edge midpoints' draw-in
    (the midpoints are edge nodes), and positive at 0.2 in."""
    run, outcome = reduced[0], reduced[1]
    margin = run.holder_margin()
    assert 0.0 < margin <= 1.0 - outcome.history[-1]["drawin_edge"] + 1e-12


def test_a_blank_drawn_into_the_opening_stops_the_run_as_a_limit():
    """With the opening 0.002 in short of the blank's edge the punch draws the edge into
    it before 0.2 in (measured: at 0.14 in; the reduced run draws the edge midpoints in
    by 0.0052 in at 0.2 in): the run stops with status ``limit`` after the converged step
    that took the edge past the plates' inner edge, and says so."""
    run = Drape(_case(**{"tools.holder_opening": "7.996"}), MPI.COMM_WORLD)
    outcome = run.run()
    assert outcome.status == "limit", outcome.reason
    assert "drawn" in outcome.reason and "holder opening" in outcome.reason
    assert outcome.history[-1]["penetration"] < 0.2
    assert run.holder_margin() <= 0.0


def test_with_stop_at_opening_false_the_run_goes_on_past_the_opening():
    """The same blank as above with ``loading.stop_at_opening = false``: the run goes on
    to 0.2 in with its edge inside the opening. Until the limit the two runs are the same
    run (the same steps: the check comes after the step); the history's
    ``holder_margin`` turns negative at the step where the first run stopped and is the
    run's own margin at the end."""
    cut = _case(**{"tools.holder_opening": "7.996"})
    stopped = Drape(cut, MPI.COMM_WORLD).run()
    assert stopped.status == "limit", stopped.reason
    run = Drape(_case(**{"tools.holder_opening": "7.996", "loading.stop_at_opening": "false"}))
    outcome = run.run()
    assert outcome.status == "completed", outcome.reason
    h = outcome.history
    assert h[-1]["penetration"] == pytest.approx(0.2)
    first = next(i for i, r in enumerate(h) if r["holder_margin"] <= 0.0)
    assert h[first]["penetration"] == stopped.history[-1]["penetration"]
    assert h[-1]["holder_margin"] == run.holder_margin() < 0.0


def _wave_indicator(run, a, where):
    """The wrinkling indicator of ``run``'s blank at zero load with the ridges
    w = a (−1)^i (i = X / h) on the nodes ``where(X)`` and flat elsewhere."""
    n = run.nodes.n_owned
    X = run.nodes.X
    u = run.system.u
    u.x.array[:] = 0.0
    i = np.rint(X[:, 0] / run.spec.hx).astype(int)
    u.x.array[: 3 * n].reshape(-1, 3)[:, 2] = np.where(where(X), a * (-1.0) ** i, 0.0)
    u.x.scatter_forward()
    return run.wrinkling()


def test_the_wrinkling_indicator_sees_ridges_on_the_free_blank_only():
    """Ridges of height ±a at the mesh's spacing h tilt every shell by θ = atan(2a/h)
    and leave the mean normal at a node inside them vertical, so on the blank inside the
    opening the indicator is θ, exactly: the ridges touch the plates' rounded edge at the
    opening's edge (a ≥ the edge radius), so the shells within one shell of it are left
    out, and the punch, tangent at the pole at zero load, leaves out those round the
    pole. The same ridges only under the plates (which they penetrate) count for
    nothing: the blank over the plates and the ring next to it are not the free blank,
    and the rest is flat. Flat everywhere: 0."""
    a, h = 0.1, float(REDUCED["mesh.cell"])
    run = Drape(_case(), MPI.COMM_WORLD)
    assert run.wrinkling() < 1e-6
    half = run.case.tools.holder_opening / 2
    under = lambda X: np.abs(X[:, :2] - run.center).max(axis=1) > half  # noqa: E731
    theta = np.degrees(np.arctan(2 * a / h))  # 21.8°
    assert _wave_indicator(run, a, lambda X: ~under(X)) == pytest.approx(theta, rel=1e-9)
    assert _wave_indicator(run, a, under) < 1e-6


def test_a_drape_with_bending_stiffness_agrees_serial_and_parallel():
    """``medium.bending_stiffness`` adds the hinge energy (interior-facet integrals on a
    membrane ghosted across the ranks' facets): the same history on COMM_SELF and
    COMM_WORLD (1e-8), a positive bending energy below the punch work, and the
    pole still at 45°."""
    case = _case(
        **{
            "loading.max_penetration": "0.1",
            "loading.output_levels": "[0.05]",
            "medium.bending_stiffness": "1e-5",
        }
    )
    runs = {
        name: Drape(case, comm)
        for name, comm in (("self", MPI.COMM_SELF), ("world", MPI.COMM_WORLD))
    }
    out = {name: run.run() for name, run in runs.items()}
    a, b = out["self"], out["world"]
    assert a.status == b.status == "completed", (a.reason, b.reason)
    assert a.steps == b.steps
    for col in ("punch_force", "max_shear_angle", "drawin_edge", "punch_work"):
        x = np.array([r[col] for r in a.history])
        y = np.array([r[col] for r in b.history])
        np.testing.assert_allclose(y, x, rtol=1e-8, atol=1e-12, err_msg=col)
    e_self, e_world = runs["self"].bending_energy(), runs["world"].bending_energy()
    assert e_world == pytest.approx(e_self, rel=1e-8)
    assert 0.0 < e_self < a.history[-1]["punch_work"]
    assert abs(a.history[-1]["pole_half_angle"] - 45.0) < 0.5


def test_a_lagged_bending_tangent_converges_to_the_same_drape():
    """``solver.lagged_tangent = "bending"``: the hinge bending's tangent assembled once per
    load-step attempt. The residual stays exact, so the drape at each output level is
    the full tangent's to the Newton tolerance's reach (measured on this 0.1 in run:
    the same 5 steps and 61 iterations, force, draw-in and shear equal to 9 digits;
    compared at 1e-6 relative)."""
    sets = {
        "loading.max_penetration": "0.1",
        "loading.output_levels": "[0.05]",
        "medium.bending_stiffness": "1e-5",
    }
    out = {}
    for how in ("none", "bending"):
        run = Drape(_case(**sets, **{"solver.lagged_tangent": how}), MPI.COMM_WORLD)
        outcome = run.run()
        assert outcome.status == "completed", (how, outcome.reason)
        out[how] = [r for r in outcome.history if r["penetration"] in (0.05, 0.1)]
        assert [r["penetration"] for r in out[how]] == [0.05, 0.1]
    for col in ("punch_force", "drawin_edge", "max_shear_angle"):
        x = np.array([r[col] for r in out["none"]])
        y = np.array([r[col] for r in out["bending"]])
        np.testing.assert_allclose(y, x, rtol=1e-6, atol=1e-12, err_msg=col)


def test_a_contact_step_limit_converges_to_the_same_drape(reduced):
    """``solver.contact_step_limit``: Newton updates that would take a node more than
    1e-4 in into a tool it does not touch yet are scaled back. The equations are the
    same, so the reduced drape converges to the same state (measured: 4 updates scaled,
    148 against 149 iterations in the same 10 steps, force, draw-in and shear equal to 9
    digits; compared at 1e-6 relative). Not with ``solver.impose_symmetry``: on this
    blank the plunging updates are asymmetric ones, and eliminated the deepest update
    takes a free node 1e-9 in into a tool, so the limiter never acts (the reduced path
    is tested on a toy in tests/unit/test_newton.py)."""
    _run, plain, _X, _u = reduced
    run = Drape(_case(**FREE, **{"solver.contact_step_limit": "1e-4"}), MPI.COMM_WORLD)
    limited = run.run()
    assert limited.status == "completed", limited.reason
    assert run.newton.scaled_updates > 0  # the limiter did act
    for out in (plain, limited):
        assert [r["penetration"] for r in out.history if r["penetration"] in (0.1, 0.2)] == [
            0.1,
            0.2,
        ]
    for col in ("punch_force", "drawin_edge", "max_shear_angle"):
        x = np.array([r[col] for r in plain.history if r["penetration"] in (0.1, 0.2)])
        y = np.array([r[col] for r in limited.history if r["penetration"] in (0.1, 0.2)])
        np.testing.assert_allclose(y, x, rtol=1e-6, atol=1e-12, err_msg=col)


def test_bending_stiffness_is_checked():
    """Negative: one line naming the field and its range."""
    from dolfinx_preform.exceptions import InputError

    with pytest.raises(InputError, match=r"medium\.bending_stiffness.*>= 0"):
        _case(**{"medium.bending_stiffness": "-1e-5"})


def test_holder_pressure_presses_the_plates_onto_the_blank():
    """``tools.holder_pressure`` p sets each plate's face p / k into the blank: every node
    fully under the plates (plan distance past the rounded edge) feels p from above and
    p from below (the nodal penalty k · penetration), which cancel; summary.json reports
    p and the clamp. Serially and under mpiexec -n 2."""
    from mpi4py import MPI

    p = 0.002  # psi
    run = Drape(_case(**{"tools.holder_pressure": str(p)}), MPI.COMM_WORLD)
    k = run.penalty
    assert run.holder_clamp == pytest.approx(p / k, rel=1e-15)
    x = run.nodes.positions(run.system.u.x.array)
    upper, lower = run.plates
    g_up, n_up, _ = upper.gap(x, 0.0)
    g_lo, n_lo, _ = lower.gap(x, 0.0)
    half = run.case.tools.holder_opening / 2
    s = np.maximum(np.abs(x[:, 0] - run.center[0]), np.abs(x[:, 1] - run.center[1])) - half
    under = s > run.case.tools.holder_edge_radius + 1e-9
    inside = s < -1e-9
    n_under = run.comm.allreduce(int(under.sum()))
    assert n_under > 0
    np.testing.assert_allclose(k * -g_up[under], p, rtol=1e-9)
    np.testing.assert_allclose(k * -g_lo[under], p, rtol=1e-9)
    np.testing.assert_allclose(n_up[under, 2] + n_lo[under, 2], 0.0, atol=1e-12)
    assert np.all(g_up[inside] > 0) and np.all(g_lo[inside] > 0)  # the opening is free


def test_holder_pressure_is_checked():
    """Negative, or so high that the plates sink half a tow into the blank: one line
    naming the field and its range."""
    from dolfinx_preform.exceptions import InputError

    with pytest.raises(InputError, match=r"tools\.holder_pressure.*>= 0"):
        _case(**{"tools.holder_pressure": "-0.001"})
    # k = 10 · 190 psi · 0.016 in / 0.5² in² = 121.6 psi/in: half a tow is 0.97 psi
    with pytest.raises(InputError, match=r"tools\.holder_pressure: 1 psi: must be in \[0, "):
        _case(**{"tools.holder_pressure": "1"})
    _case(**{"tools.holder_pressure": "0.9"})


@pytest.mark.parametrize("method", ["eliminate", "penalty"])
def test_imposed_symmetry_leaves_a_symmetric_drape_as_it_is(reduced, method):
    """``solver.impose_symmetry`` holds the diagonal mirrors (hence the 180° rotation)
    on every node pair they map onto each other: by solving for the symmetric
    displacements only (``eliminate``, the default) or by a stiff tie (``penalty``). The
    reduced drape is symmetric anyway (to 1e-6, above), so held either way it is the same
    run: the same steps and punch forces to 1e-6, and the symmetries hold to rounding.
    Eliminated, the 867 unknowns of the 17 × 17 nodes become 225: 256 nodes on neither
    diagonal in orbits of four (3 dofs each), 32 on one diagonal in pairs (2 each: along
    it and in z), the centre in z only."""
    free = reduced[1]
    case = _case(**{"solver.impose_symmetry": "true", "solver.symmetry_method": method})
    run = Drape(case, MPI.COMM_WORLD)
    held = run.run()
    assert held.status == "completed", held.reason
    assert [r["penetration"] for r in held.history] == [r["penetration"] for r in free.history]
    np.testing.assert_allclose(
        [r["punch_force"] for r in held.history],
        [r["punch_force"] for r in free.history],
        rtol=1e-6,
    )
    pairs, _maps = run.symmetry_pairs()
    n = run.comm.allreduce(run.nodes.n_owned)
    assert len(pairs) == n + 17  # each mirror: (n + the 17 nodes on it) / 2 pairs, 17²= n
    if method == "penalty":
        assert run.reduction is None
        viol = np.abs(run.tie.violation(run.system.u.x.array)).max()
        assert viol < 1e-12 * np.abs(reduced[3]).max()
    else:
        assert run.tie is None
        assert run.reduction.n_reduced == 64 * 3 + 16 * 2 + 1
    errs = run.symmetry_errors()
    assert max(errs[k] for k in ("diagonal_mirror", "antidiagonal_mirror", "rotation_180")) < 1e-12


def test_impose_symmetry_is_checked():
    """Implicit only, on a square ±45° blank only: one line naming the field."""
    from dolfinx_preform.exceptions import InputError

    with pytest.raises(InputError, match=r"solver\.impose_symmetry: true: the explicit"):
        _case(**{"solver.impose_symmetry": "true", "solver.method": "explicit"})
    with pytest.raises(InputError, match=r"solver\.impose_symmetry: true: the blank 8.0 × 7.0 in"):
        _case(**{"solver.impose_symmetry": "true", "mesh.width": "7"})
    with pytest.raises(InputError, match=r"solver\.impose_symmetry: true: tows at ±26\.565"):
        _case(**{"solver.impose_symmetry": "true", "mesh.fiber_angle": ATAN_HALF})


def test_the_symmetry_is_imposed_by_default_where_it_exists():
    """Not given, ``solver.impose_symmetry`` is true for an implicit run on a square ±45°
    blank and false where the key would be refused (explicit, a rectangle, other tow
    angles); given, it is what it says."""
    assert _case().solver.impose_symmetry is True
    assert _case(**{"solver.method": "explicit"}).solver.impose_symmetry is False
    assert _case(**{"mesh.width": "7"}).solver.impose_symmetry is False
    assert _case(**{"mesh.fiber_angle": ATAN_HALF}).solver.impose_symmetry is False
    assert _case(**FREE).solver.impose_symmetry is False


#: The clamped drape at cell 1/2 in: the thesis shells' bending stiffness (3.4e-6 lbf·in)
#: and friction 0.3 (its holder pressure and the rest per test), the symmetry free as
#: when the figures below were measured (a test that ties it says so).
CLAMPED = [
    "mesh.cell=0.5",
    "medium.bending_stiffness=3.4e-6",
    "tools.friction=0.3",
    "solver.impose_symmetry=false",
]


def _clamped_to_half_inch(*steps: str):
    """The clamped drape at 0.05 psi with tows in compression to 0.5 in, with the
    ``steps`` sets: its outcome."""
    sets = [
        "tools.holder_pressure=0.05",
        "tows.compression_ratio=1",
        "solver.stall_iterations=4",
        "loading.max_penetration=0.5",
        "output.fields=false",
        "output.plots=false",
        "output.checkpoint_every=0",
    ]
    case = load_case("drape", overrides=[*CLAMPED, *sets, *steps])
    out = Drape(case, MPI.COMM_WORLD).run()
    assert out.status == "completed", out.reason
    return out


def test_the_clamped_drape_does_not_depend_on_the_load_step():
    """The holder's friction sticks elastically up to 1e-3 in and then slides at the full
    Coulomb force, with that elastic slip carried from step to step
    (``tools.friction_law = "stick_slip"``), so the answer converges as the steps shrink.
    Measured at 0.5 in: 0.044978 lbf with the default steps (max 0.1 in, 10 steps) and
    0.044980 lbf with steps of 0.01 in (5e-5 relative); frictionless, 0.00118 lbf. The
    slip-rate law of session 8 gave 0.04111 against 0.04178 lbf (1.6 %: it creeps below
    v_ε, and more so in longer steps), so the 0.5 % allowed here fails it; the
    step-slip law before it gave 0.0421 and 0.0184 lbf (max_step 0.1 and 0.005 in,
    symmetry imposed, on the way to 1.5 in): it vanished as the steps shrank."""
    coarse = _clamped_to_half_inch().history[-1]["punch_force"]
    fine = _clamped_to_half_inch("loading.max_step=0.01", "loading.initial_step=0.01")
    fine = fine.history[-1]["punch_force"]
    assert coarse > 0.03  # the holder's friction holds (frictionless: 0.00118 lbf)
    assert coarse == pytest.approx(fine, rel=0.005)


def test_the_velocity_predictor_keeps_the_answer_with_fewer_iterations():
    """``solver.predictor = "velocity"`` (the default) starts each step from
    u_n + Δt v_n; ``"none"`` from u_n. The clamped drape to 0.5 in: the same force to
    the steps' own accuracy, in fewer Newton iterations (measured: 79 iterations in 10
    steps and 2 rejected attempts against 111 in 12 steps and 4 rejected attempts;
    0.044978 against 0.044959 lbf, and 0.044980 lbf with steps of 0.01 in)."""
    vel = _clamped_to_half_inch()
    none = _clamped_to_half_inch("solver.predictor=none")
    assert vel.newton_iterations < none.newton_iterations
    f_vel, f_none = (o.history[-1]["punch_force"] for o in (vel, none))
    assert f_vel == pytest.approx(f_none, rel=0.02)


def _clamped(compression_ratio: float, *extra: str):
    """The clamped drape (:data:`CLAMPED`) at 0.02 psi to 2.5 in (and the ``extra``
    sets)."""
    sets = ["tools.holder_pressure=0.02", f"tows.compression_ratio={compression_ratio!r}"]
    case = load_case("drape", overrides=[*CLAMPED, *sets, *extra])
    run = Drape(case, MPI.COMM_WORLD)
    return run, run.run()


def _assert_clamped_drape_is_physical(run, out):
    assert out.status == "completed", out.reason
    last = out.history[-1]
    assert last["penetration"] == pytest.approx(2.5)
    assert abs(2 * last["pole_half_angle"] - 90.0) < 1.0
    assert max(r["max_tow_strain"] for r in out.history) < 1e-3
    assert last["kinetic_energy"] < 0.05 * last["punch_work"]
    assert last["dissipated_energy"] < 0.05 * last["punch_work"]
    assert run.holder_margin() > 0.0
    # the corners on the diagonal tows are drawn in as far as an inextensible tow over
    # the punch and the plates' edge needs (0.727 in at 2.5 in; measured 0.723–0.724 in)
    kinematic = run.kinematic_corner_drawin(2.5)
    assert last["drawin_corner_tow"] == pytest.approx(kinematic, rel=0.02)


@pytest.mark.slow
def test_clamped_drape_at_cell_1_2_reaches_2_5_in():
    """``pytest -m slow``: with slack tows (the default) the clamped drape reaches 2.5 in
    with every step converged (measured with the stick-slip friction and the velocity
    predictor: 292 steps, 4052 Newton iterations, 68 s on a loaded machine; edge drawn
    in 0.73 in, 0.15 in left on the plates; with the slip-rate friction 329 steps and
    4398 iterations). The pole tows stay at 90° ± 1°, tow strains below 1e-3, kinetic and
    dissipated energy below 5 % of the punch work (0.008 %, 0.85 %), the diagonal tows'
    corners drawn in as the kinematics says (0.721 against 0.727 in). Not asserted: the
    exact symmetries (measured: the diagonal mirror off by 1.4e-6 at the end, the 180°
    rotation by 1.0e-6; with the slip-rate friction 3.6 % and 2.3 %: a bifurcation that
    the holder's friction starts, see :mod:`dolfinx_preform.cases.drape`) and "no
    wrinkles" (indicator 41° over the free blank)."""
    _assert_clamped_drape_is_physical(*_clamped(0.0))


@pytest.mark.slow
def test_clamped_drape_with_tows_in_compression_keeps_its_symmetries():
    """``pytest -m slow``: tows that keep their EA in compression (as the thesis'
    LS-DYNA trusses), with the slip-rate friction (``tools.friction_law = "slip_rate"``),
    reach 2.5 in with the same physics and keep the exact symmetries: measured at the end
    9.3e-15 (diagonal mirror), 5.1e-15 (180° rotation), serially, 239 steps, 4080 Newton
    iterations, 55 s on a loaded machine. With the stick-slip friction (the default) the
    same run also reaches 2.5 in (259 steps, 5105 iterations) but leaves the symmetric
    branch: 7.5 % off the diagonal mirror at the end; its viscous regime is what holds
    this run on the symmetric branch. Only the end state is checked here."""
    run, out = _clamped(1.0, "tools.friction_law=slip_rate")
    _assert_clamped_drape_is_physical(run, out)
    errs = run.symmetry_errors()
    assert max(errs[k] for k in ("diagonal_mirror", "antidiagonal_mirror", "rotation_180")) < 1e-6


@pytest.mark.slow
def test_clamped_drape_with_slack_tows_follows_the_symmetric_branch_when_tied():
    """``pytest -m slow``: the clamped run with slack tows (which bifurcates with the
    slip-rate friction, above) with ``solver.impose_symmetry``: the same physics to
    2.5 in, and the exact symmetries to
    rounding (measured with the stick-slip friction and the symmetry eliminated, the
    default: 0 to print precision, 281 steps, 2688 Newton iterations; tied by the
    penalty 292 steps and 4065 iterations, against the free run's 292 and 4052; with the
    slip-rate friction and the penalty 306 steps and 4097 iterations, the free run 329
    and 4398)."""
    run, out = _clamped(0.0, "solver.impose_symmetry=true")
    _assert_clamped_drape_is_physical(run, out)
    errs = run.symmetry_errors()
    assert max(errs[k] for k in ("diagonal_mirror", "antidiagonal_mirror", "rotation_180")) < 1e-9
