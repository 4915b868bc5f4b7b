"""Tests of the plain-numpy umat41 reference (dolfinx_preform.materials.reference).

Expected values come from the thesis (moduli 10 / 20 / 190 psi and G = 60 psi in §2.5, the
thresholds -0.45 / -0.80 and ν = 0.1 / 0.3 in the Appendix A listing), from the BRIEF
(26.8° and 18.5° half angles for the thresholds) or from closed forms derived in the
comments; no value is copied from a run of the code under test.
"""

import math

import numpy as np
import pytest

from dolfinx_preform.materials.reference import (
    STAGE1_POISSON_ASSUMED,
    MaterialPoint,
    ParameterError,
    TransitionMediumParameters,
    box_log_strains,
    closed_form_stress,
    drive,
    plane_stress_stiffness,
    stage_of,
    trilinear_uniaxial,
    umat41_shell,
)

try:
    from hypothesis import given, settings
    from hypothesis import strategies as st

    HAVE_HYPOTHESIS = True
except ImportError:  # hypothesis is a test dependency; keep the rest runnable without it
    HAVE_HYPOTHESIS = False

P = TransitionMediumParameters()
ROUNDOFF = 1e-9  # psi; sums of ~10^4 increments of stresses ~10^2 psi lose ~1e-11


def switch_error_bound(params, max_abs_increment, transitions=((1, 2), (2, 3))):
    """Largest |σ_drive - σ_closed| (psi) a finite-increment run can show.

    Within a stage the update is linear, so increments of any size are exact there. At a
    threshold the subroutine picks the stage from the history *after* the increment, so the
    one increment that crosses it is charged entirely at the new stiffness, although the part
    of it before the threshold belongs to the old one: an error of (C_new - C_old) applied to
    at most that whole increment, per crossing, and nothing after. So, componentwise,
    |error| <= Σ_crossings |C_new - C_old| @ |Δε|max. ``transitions`` lists the crossings
    of the path (default: a monotone compression through stages 1 -> 2 -> 3); returns the
    largest component plus round-off.
    """
    d = np.abs(np.asarray(max_abs_increment, dtype=float))
    bound = sum(np.abs(params.stiffness(b) - params.stiffness(a)) @ d for a, b in transitions)
    return float(np.max(bound)) + ROUNDOFF


# --- parameters ------------------------------------------------------------------------


def test_defaults_are_the_thesis_values():
    # §2.5: 10 / 20 / 190 psi and G = 60 psi; listing: 0.1 / 0.3, -0.45 / -0.80; Table 1:
    # tow thickness 0.016 in; stage-1 ν is cm(2), not given by the thesis (assumed).
    assert (P.E1, P.E2, P.E3, P.G) == (10.0, 20.0, 190.0, 60.0)
    assert (P.nu1, P.nu2, P.nu3) == (STAGE1_POISSON_ASSUMED, 0.1, 0.3)
    assert (P.eps_stage2, P.eps_stage3) == (-0.45, -0.80)
    assert (P.capa, P.thickness) == (1.0, 0.016)


def test_parameters_are_frozen():
    with pytest.raises(AttributeError):
        P.E1 = 5.0


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("E1", 0.0, "must be > 0"),
        ("E2", -3, "must be > 0"),
        ("E3", math.inf, "must be > 0"),
        ("G", -1.0, "must be > 0"),
        ("nu1", 0.5, "(-1, 0.5)"),
        ("nu2", -1.0, "(-1, 0.5)"),
        ("nu3", math.nan, "real number"),
        ("eps_stage2", 0.0, "(-inf, 0)"),
        ("eps_stage3", -0.45, "(-inf, eps_stage2"),
        ("eps_stage3", -math.inf, "(-inf, eps_stage2"),
        ("capa", 0.0, "(0, 1]"),
        ("capa", 1.5, "(0, 1]"),
        ("thickness", 0.0, "must be > 0"),
        ("E1", "ten", "real number"),
        ("E1", True, "real number"),
    ],
)
def test_parameter_validation_names_the_field(field, value, words):
    with pytest.raises(ParameterError) as info:
        TransitionMediumParameters(**{field: value})
    message = str(info.value)
    assert message.startswith(f"transition_medium.{field} = ")
    assert words in message
    assert "\n" not in message
    assert info.value.field == field
    assert isinstance(info.value, ValueError)


def test_parameter_message_format():
    with pytest.raises(ParameterError, match=r"^transition_medium\.E2 = -3 psi: must be > 0"):
        TransitionMediumParameters(E2=-3)


def test_integer_inputs_are_stored_as_floats():
    p = TransitionMediumParameters(E1=10, G=60)
    assert isinstance(p.E1, float) and isinstance(p.G, float)


def test_jamming_angles_of_the_default_thresholds():
    # BRIEF §3: read as log strains, -0.45 and -0.80 are half angles 26.8° and 18.5° for the
    # box W/W0 = sin θ / sin 45°.
    t2, t3 = P.jamming_half_angles()
    assert abs(t2 - 26.8) < 0.05
    assert abs(t3 - 18.5) < 0.05


def test_from_jamming_angles_reproduces_the_thresholds():
    p = TransitionMediumParameters.from_jamming_angles(26.8, 18.5)
    # ln(sin 26.8° / sin 45°) = -0.44993, ln(sin 18.5° / sin 45°) = -0.80144 (hand-evaluated)
    assert p.eps_stage2 == pytest.approx(-0.45, abs=2e-3)
    assert p.eps_stage3 == pytest.approx(-0.80, abs=2e-3)
    assert p.eps_stage2 == pytest.approx(math.log(math.sin(math.radians(26.8)) / math.sqrt(0.5)))
    # and back again
    assert p.jamming_half_angles() == pytest.approx((26.8, 18.5), abs=1e-10)


def test_from_jamming_angles_round_trip_and_others():
    p = TransitionMediumParameters.from_jamming_angles(30.0, 20.0, 50.0, E3=100.0, capa=0.5)
    assert (p.E3, p.capa) == (100.0, 0.5)
    assert p.jamming_half_angles(50.0) == pytest.approx((30.0, 20.0), abs=1e-10)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"half_angle_stage2_deg": 50.0, "half_angle_stage3_deg": 18.0}, "half_angle_stage2_deg"),
        ({"half_angle_stage2_deg": 20.0, "half_angle_stage3_deg": 25.0}, "half_angle_stage3_deg"),
        ({"half_angle_stage2_deg": 20.0, "half_angle_stage3_deg": 0.0}, "half_angle_stage3_deg"),
        (
            {
                "half_angle_stage2_deg": 20.0,
                "half_angle_stage3_deg": 10.0,
                "initial_half_angle_deg": 95,
            },
            "initial_half_angle_deg",
        ),
    ],
)
def test_from_jamming_angles_validation(kwargs, field):
    with pytest.raises(ParameterError, match=rf"^transition_medium\.{field} = .* deg: must be"):
        TransitionMediumParameters.from_jamming_angles(**kwargs)


def test_box_log_strains():
    # at θ0 the box is undeformed; at 30° from 45°: ln(cos30/cos45), ln(sin30/sin45)
    ex, ey = box_log_strains(45.0)
    assert (float(ex), float(ey)) == pytest.approx((0.0, 0.0), abs=1e-15)
    ex, ey = box_log_strains(30.0)
    assert float(ex) == pytest.approx(math.log(math.sqrt(3.0) / 2.0 / math.sqrt(0.5)))
    assert float(ey) == pytest.approx(math.log(0.5 / math.sqrt(0.5)))


# --- stage selection -------------------------------------------------------------------


def test_stage_at_and_around_the_thresholds():
    # listing: stage 1 if hisv(2) .gt. -0.45; stage 3 if hisv(2) .lt. -0.80; else stage 2
    below = np.nextafter
    assert stage_of(0.0, P) == 1
    assert stage_of(0.3, P) == 1  # transverse tension stays in stage 1
    assert stage_of(below(-0.45, 0.0), P) == 1
    assert stage_of(-0.45, P) == 2  # not .gt.: the threshold itself is stage 2
    assert stage_of(below(-0.45, -1.0), P) == 2
    assert stage_of(below(-0.80, 0.0), P) == 2
    assert stage_of(-0.80, P) == 2  # not .lt.: the threshold itself is stage 2
    assert stage_of(below(-0.80, -1.0), P) == 3
    assert stage_of(-5.0, P) == 3


def test_stage_of_is_vectorised_and_returns_int():
    e = np.array([[0.0, -0.45, -0.6], [-0.8, -0.80001, -0.4]])
    s = stage_of(e, P)
    assert s.shape == e.shape
    assert np.issubdtype(s.dtype, np.integer)
    np.testing.assert_array_equal(s, [[1, 2, 2], [2, 3, 1]])
    assert isinstance(stage_of(-0.1), int)


def test_stage_of_follows_parameters():
    p = TransitionMediumParameters(eps_stage2=-0.1, eps_stage3=-0.2)
    np.testing.assert_array_equal(stage_of([-0.05, -0.15, -0.25], p), [1, 2, 3])


# --- stiffness -------------------------------------------------------------------------


@pytest.mark.parametrize(("E", "nu"), [(10.0, 0.1), (20.0, 0.1), (190.0, 0.3), (7.0, -0.4)])
def test_stiffness_is_plane_stress_hooke(E, nu):
    C = plane_stress_stiffness(E, nu, 60.0, 1.0)
    hooke = E / (1.0 - nu**2) * np.array([[1.0, nu], [nu, 1.0]])
    np.testing.assert_allclose(C[:2, :2], hooke, rtol=1e-14)
    assert C[2, 2] == 60.0
    np.testing.assert_array_equal(C[:2, 2], 0.0)
    np.testing.assert_array_equal(C[2, :2], 0.0)


def test_shear_entry_is_capa_g_independent_of_e_and_nu():
    shears = {
        plane_stress_stiffness(E, nu, 60.0, 0.8)[2, 2] for E in (1, 10, 190) for nu in (0, 0.3)
    }
    assert shears == {0.8 * 60.0}
    # and not the isotropic E / (2(1+ν)): 190 / 2.6 = 73.1 psi would be that for stage 3
    assert P.stiffness(3)[2, 2] == 60.0


@pytest.mark.parametrize("stage", [1, 2, 3])
def test_subroutine_update_is_the_stiffness(stage):
    # One call of the shell branch from a state inside the stage, one unit-direction increment
    # at a time, gives the columns of C_stage (the increment is too small to leave the stage).
    inside = {1: -0.1, 2: -0.6, 3: -0.9}[stage]
    h = 1e-4
    C = P.stiffness(stage)
    for j, column in enumerate(np.eye(3)):
        point = MaterialPoint(P, hisv=[0.0, inside])
        state = point.update(h * column)
        assert state.stage == stage
        np.testing.assert_allclose(state.in_plane_stress, h * C[:, j], rtol=1e-13, atol=1e-18)


@pytest.mark.parametrize("stage", [1, 2, 3])
def test_thickness_increment_makes_sigma_zz_zero(stage):
    # eps(3) = -q1 (e1 + e2) / (q1 + g2) = -ν/(1-ν) (e1 + e2): σ_zz = 0 in 3D Hooke
    inside = {1: -0.1, 2: -0.6, 3: -0.9}[stage]
    _, nu = P.moduli(stage)
    point = MaterialPoint(P, stress=[0, 0, 5.0, 0, 0, 0], hisv=[0.0, inside])
    state = point.update([1e-3, -2e-3, 0.0])
    assert state.stress[2] == 0.0  # sig(3) = 0.0, whatever came in
    assert state.thickness_strain == pytest.approx(-nu / (1.0 - nu) * (1e-3 - 2e-3), rel=1e-13)


def test_transverse_shears_use_capa_g():
    p = TransitionMediumParameters(capa=0.5)
    point = MaterialPoint(p)
    state = point.update([0.0, 0.0, 123.0, 2e-3, 3e-3, 4e-3])  # zz input is overwritten
    # sig(4..6) += capa*g*eps(4..6) with g = 60
    np.testing.assert_allclose(state.stress[3:], 0.5 * 60.0 * np.array([2e-3, 3e-3, 4e-3]))
    assert state.thickness_strain == 0.0


def test_umat41_shell_updates_in_place_like_fortran():
    sig = [0.0] * 6
    hisv = [0.0, -0.44]
    eps = [0.0, -0.02, 9.9, 0.0, 0.0, 0.0]
    stage = umat41_shell(sig, hisv, eps, P)
    # history first: hisv(2) = -0.46 < -0.45, so this very increment is stage 2
    assert stage == 2
    assert hisv == pytest.approx([0.0, -0.46])
    assert eps[2] == pytest.approx(-0.1 / 0.9 * -0.02)
    assert sig[1] == pytest.approx(P.stiffness(2)[1, 1] * -0.02)


# --- trial / commit --------------------------------------------------------------------


def test_trial_does_not_change_state_until_commit():
    point = MaterialPoint(P)
    before = point.state
    trial = point.trial([0.0, -0.5, 0.01])
    assert point.state is before
    np.testing.assert_array_equal(point.stress, 0.0)
    np.testing.assert_array_equal(point.hisv, 0.0)
    assert point.stage == 1
    assert trial.stage == 2 and trial.hisv[1] == -0.5
    # a second trial replaces the first and still starts from the committed state
    trial = point.trial([0.0, -0.1, 0.0])
    assert trial.hisv[1] == -0.1 and trial.stage == 1
    committed = point.commit()
    assert committed is trial and point.state is trial
    with pytest.raises(RuntimeError):
        point.commit()
    # an explicit state can be committed too
    other = point.trial([0.0, -0.1, 0.0])
    point.commit(other)
    assert point.hisv[1] == pytest.approx(-0.2)


def test_states_are_read_only():
    state = MaterialPoint(P).update([1e-3, 0.0, 0.0])
    with pytest.raises(ValueError):
        state.stress[0] = 1.0
    with pytest.raises(ValueError):
        state.hisv[0] = 1.0


def test_update_equals_trial_then_commit():
    a, b = MaterialPoint(P), MaterialPoint(P)
    for d in ([0, -0.3, 0.01], [0.1, -0.3, 0.0], [0.0, -0.3, -0.02]):
        sa = a.update(d)
        b.trial(d)
        sb = b.commit()
        np.testing.assert_array_equal(sa.stress, sb.stress)
        assert sa.stage == sb.stage


# --- driver against the closed forms ---------------------------------------------------


def proportional_path(exx_per_eyy, n=997, eyy_end=-1.0):
    # 997 rows: the rows' e_yy do not land on -0.45 or -0.80, so the crossing increments
    # carry a real switching error (the bound below is then not trivially met)
    eyy = np.linspace(eyy_end / n, eyy_end, n)
    return np.column_stack([exx_per_eyy * eyy, eyy, np.zeros(n)])


def box_path(n=997, final_half_angle=15.0):
    # pure scissoring of the box from 45° to 15°: e_y = ln(sin 15/sin 45) = -1.005, stage 3
    theta = np.linspace(45.0, final_half_angle, n + 1)[1:]
    ex, ey = box_log_strains(theta)
    return np.column_stack([ex, ey, np.zeros(n)])


@pytest.mark.parametrize(
    "path",
    [proportional_path(0.0), proportional_path(-0.5), box_path()],
    ids=["exx=0", "lateral-extension", "box-scissoring"],
)
@pytest.mark.parametrize("substeps", [1, 4])
def test_driver_matches_closed_form_through_all_stages(path, substeps):
    records = drive(path, P, substeps=substeps)
    exact = closed_form_stress(path, P)
    assert set(records.stage.tolist()) == {1, 2, 3}
    increments = np.abs(np.diff(path, axis=0, prepend=np.zeros((1, 3)))).max(axis=0)
    tol = switch_error_bound(P, increments / substeps)
    error = np.abs(records.in_plane_stress - exact).max()
    assert error <= tol
    # history = accumulated strain; the stage is that of the accumulated e_y
    np.testing.assert_allclose(records.hisv, path[:, :2], atol=1e-12)
    np.testing.assert_array_equal(records.stage, stage_of(records.hisv[:, 1], P))


def test_driver_converges_to_closed_form():
    path = proportional_path(-0.5, n=97)
    exact = closed_form_stress(path, P)
    errors = [np.abs(drive(path, P, substeps=m).in_plane_stress - exact).max() for m in (1, 8, 64)]
    increments = np.abs(np.diff(path, axis=0, prepend=np.zeros((1, 3)))).max(axis=0)
    for m, error in zip((1, 8, 64), errors, strict=True):
        assert error <= switch_error_bound(P, increments / m)
    assert errors[2] < errors[0]


def test_closed_form_of_fixed_exx_compression():
    # e_xx = 0, e_yy: 0 -> -1: σ_yy = Σ_s E_s/(1-ν_s²) l_s with l = (-0.45, -0.35, -0.20)
    # and σ_xx = Σ_s E_s ν_s/(1-ν_s²) l_s (plane-stress Hooke per stage)
    lengths = {1: -0.45, 2: -0.35, 3: -0.20}
    expect_yy = sum(P.moduli(s)[0] / (1 - P.moduli(s)[1] ** 2) * lengths[s] for s in (1, 2, 3))
    expect_xx = sum(
        P.moduli(s)[0] * P.moduli(s)[1] / (1 - P.moduli(s)[1] ** 2) * lengths[s] for s in (1, 2, 3)
    )
    sigma = closed_form_stress([[0.0, -1.0, 0.0]], P)[0]
    assert sigma == pytest.approx([expect_xx, expect_yy, 0.0], rel=1e-14)


def test_trilinear_uniaxial_curve():
    # Fig. 23 curve: slopes E1, E2, E3 with breaks at -0.45 and -0.80
    e = np.array([0.1, -0.2, -0.45, -0.6, -0.8, -1.0])
    sigma, ex = trilinear_uniaxial(e, P)
    expect = [1.0, -2.0, -4.5, -4.5 - 3.0, -4.5 - 7.0, -4.5 - 7.0 - 38.0]
    np.testing.assert_allclose(sigma, expect, rtol=1e-14)
    np.testing.assert_allclose(ex[:3], -P.nu1 * e[:3], rtol=1e-14)


def test_driver_reproduces_uniaxial_curve():
    # feed the free lateral strain of the closed form: σ_xx stays ~0, σ_yy follows Fig. 23
    eyy = np.linspace(-1.0 / 997, -1.0, 997)
    sigma_yy, exx = trilinear_uniaxial(eyy, P)
    path = np.column_stack([exx, eyy, np.zeros_like(eyy)])
    records = drive(path, P)
    increments = np.abs(np.diff(path, axis=0, prepend=np.zeros((1, 3)))).max(axis=0)
    tol = switch_error_bound(P, increments)
    assert np.abs(records.stress[:, 1] - sigma_yy).max() <= tol
    assert np.abs(records.stress[:, 0]).max() <= tol


def test_driver_increments_mode_and_max_increment():
    total = proportional_path(0.0, n=10)
    by_total = drive(total, P, max_increment=1e-3)
    incr = np.diff(total, axis=0, prepend=np.zeros((1, 3)))
    by_incr = drive(incr, P, increments=True, max_increment=1e-3)
    np.testing.assert_allclose(by_total.stress, by_incr.stress, rtol=1e-12, atol=1e-12)
    assert by_total.substeps.min() == math.ceil(0.1 / 1e-3)
    np.testing.assert_allclose(by_total.strain, total, atol=1e-12)


def test_driver_rejects_bad_input():
    with pytest.raises(ValueError):
        drive(np.zeros((3, 2)), P)
    with pytest.raises(ValueError):
        drive(np.zeros((3, 3)), P, substeps=0)


# --- history dependence ----------------------------------------------------------------


def test_unloading_from_stage_3_keeps_stage_3_modulus():
    # load in transverse compression to e_yy = -0.9 (stage 3), then unload by 0.05: the
    # stage follows hisv(2) = -0.85 < -0.80, so the unloading slope is stage 3's
    # E3/(1-ν3²) = 208.8 psi, not the initial E1/(1-ν1²) = 10.1 psi of the same strain range
    load = proportional_path(0.0, n=900, eyy_end=-0.9)
    records = drive(np.vstack([load, [[0.0, -0.85, 0.0]]]), P, substeps=10)
    assert records.stage[-2] == 3 and records.stage[-1] == 3
    d_sigma = records.in_plane_stress[-1] - records.in_plane_stress[-2]
    np.testing.assert_allclose(d_sigma, P.stiffness(3) @ [0.0, 0.05, 0.0], rtol=1e-12)
    # with e_xx fixed the stress depends on e_yy alone, so unloading retraces the loading
    # curve: the state reached by unloading equals the one reached by loading only (up to
    # the switching error of the two crossings on the way down)
    loaded_only = closed_form_stress([[0.0, -0.85, 0.0]], P)[0]
    tol = switch_error_bound(P, [0.0, 1e-4, 0.0])
    assert np.abs(records.in_plane_stress[-1] - loaded_only).max() <= tol


def test_unloading_past_a_threshold_is_not_latched():
    # hisv(2) is a signed sum: unloading back above -0.80 returns to stage 2 (the listing does
    # not latch the stage; the thesis does not model unloading at all)
    path = [[0.0, -0.9, 0.0], [0.0, -0.7, 0.0]]
    records = drive(path, P, max_increment=1e-4)
    assert records.stage.tolist() == [3, 2]
    exact = closed_form_stress(path, P)
    tol = switch_error_bound(P, [0.0, 1e-4, 0.0], ((1, 2), (2, 3), (3, 2)))  # down, up
    assert np.abs(records.in_plane_stress - exact).max() <= tol


def test_lateral_strain_history_makes_the_stress_path_dependent():
    # two paths to the same (e_xx, e_yy) = (0.3, -0.9): the hypoelastic rate form with a
    # stage that depends on e_yy is not integrable, so σ_xx differs (stiffness of the stage
    # in which e_xx was applied): e_xx first (stage 1) vs e_xx last (stage 3)
    first = closed_form_stress([[0.3, 0.0, 0.0], [0.3, -0.9, 0.0]], P)[-1]
    last = closed_form_stress([[0.0, -0.9, 0.0], [0.3, -0.9, 0.0]], P)[-1]
    c1, c3 = P.stiffness(1), P.stiffness(3)
    assert last[0] - first[0] == pytest.approx((c3[0, 0] - c1[0, 0]) * 0.3, rel=1e-12)
    for path, expect in (
        ([[0.3, 0.0, 0.0], [0.3, -0.9, 0.0]], first),
        ([[0.0, -0.9, 0.0], [0.3, -0.9, 0.0]], last),
    ):
        got = drive(path, P, max_increment=1e-4).in_plane_stress[-1]
        assert np.abs(got - expect).max() <= switch_error_bound(P, [1e-4, 1e-4, 0.0])


# --- property tests --------------------------------------------------------------------

if HAVE_HYPOTHESIS:
    stage_interiors = {1: (-0.44, 0.3), 2: (-0.79, -0.46), 3: (-1.5, -0.81)}

    @settings(max_examples=60, deadline=None, derandomize=True)
    @given(
        stage=st.sampled_from([1, 2, 3]),
        a=st.floats(0.0, 1.0),
        b=st.floats(0.0, 1.0),
        dexx=st.floats(-0.2, 0.2),
        dgxy=st.floats(-0.2, 0.2),
        weights=st.lists(st.floats(0.01, 1.0), min_size=1, max_size=12),
    )
    def test_split_of_a_path_inside_one_stage_does_not_matter(stage, a, b, dexx, dgxy, weights):
        # a straight path between two points inside one stage; e_yy monotone along it, so
        # every intermediate hisv(2) stays inside the stage and C is constant
        lo, hi = stage_interiors[stage]
        y0, y1 = lo + a * (hi - lo), lo + b * (hi - lo)
        start = np.array([0.0, y0, 0.0])
        delta = np.array([dexx, y1 - y0, dgxy])
        fractions = np.asarray(weights) / np.sum(weights)
        one = MaterialPoint(P)
        one.update(start)  # one increment to the start: stage of y0 applies
        many = MaterialPoint(P)
        many.update(start)
        one.update(delta)
        for f in fractions:
            many.update(f * delta)
        assert one.stage == many.stage == stage
        scale = 1.0 + np.abs(one.stress).max()
        np.testing.assert_allclose(many.stress, one.stress, rtol=0, atol=1e-12 * scale)
        expect = P.stiffness(stage) @ (start + delta)
        np.testing.assert_allclose(one.in_plane_stress, expect, rtol=0, atol=1e-12 * scale)

    @settings(max_examples=25, deadline=None, derandomize=True)
    @given(
        exx_per_eyy=st.floats(-1.0, 0.5),
        eyy_end=st.floats(-1.3, -0.05),
        n=st.integers(5, 80),
    )
    def test_driver_within_switch_bound_of_closed_form(exx_per_eyy, eyy_end, n):
        path = proportional_path(exx_per_eyy, n=n, eyy_end=eyy_end)
        records = drive(path, P)
        exact = closed_form_stress(path, P)
        increments = np.abs(path[0])  # equal increments: the first row is one of them
        assert np.abs(records.in_plane_stress - exact).max() <= switch_error_bound(P, increments)

else:

    @pytest.mark.skip(reason="hypothesis is not installed")
    def test_split_of_a_path_inside_one_stage_does_not_matter():
        pass
