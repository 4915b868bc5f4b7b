"""Case files (dolfinx_preform.config): defaults, one-line errors, --set, TOML round trip.

Expected defaults come from the thesis (Table 1: E = 10.0e6 psi, tow 0.21 × 0.016 in;
§2.5 and Appendix A: 10 / 20 / 190 psi, ν 0.1 / 0.3, G = 60 psi, thresholds -0.45 / -0.80;
§3.2-3.4: 16 × 8 in, h = 1/6 in, ±45°, run to 25 % with shapes at 10 / 15 / 20 / 25 %)
and the BRIEF (26.8° and 18.5° half angles for the thresholds).
"""

import json
import math
import pickle
import tempfile
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from dolfinx_preform.config import (
    CASES,
    BiasExtensionCase,
    DrapeLoadingConfig,
    LoadingConfig,
    MediumConfig,
    MeshConfig,
    OutputConfig,
    SolverConfig,
    TowConfig,
    case_to_dict,
    case_to_toml,
    load_case,
    parse_set,
)
from dolfinx_preform.exceptions import InputError
from dolfinx_preform.materials import TransitionMediumParameters

NAME = "bias-extension"
NAN, INF = float("nan"), float("inf")


def assert_one_error(excinfo, field):
    """One InputError naming ``field``, its text one line starting with it."""
    e = excinfo.value
    assert isinstance(e, InputError)
    text = str(e)
    assert "\n" not in text and "\r" not in text
    assert e.field == field, text
    assert text.startswith(f"{field}: "), text
    assert e.message and len(e.message) > 10, text
    return text


def write_toml(directory, name, text, comm):
    """A case file of this rank's own (no collective: ranks never share it)."""
    path = Path(directory) / f"{Path(name).stem}-rank{comm.rank}.toml"
    path.write_text(text, encoding="utf-8")
    return path


# --- defaults ----------------------------------------------------------------------------


def test_defaults_are_the_thesis_bias_extension_case():
    c = load_case(NAME)
    assert c == BiasExtensionCase()
    assert c.case == "bias-extension"
    assert (c.mesh.length, c.mesh.width, c.mesh.fiber_angle) == (16.0, 8.0, 45.0)
    assert c.mesh.cell == 1 / 6
    spec = c.mesh.spec()
    assert (spec.nx, spec.ny, spec.num_quads) == (96, 48, 4608)  # 4608 shells (BRIEF §4)
    assert (c.tows.E, c.tows.width, c.tows.thickness, c.tows.section) == (
        10.0e6,
        0.21,
        0.016,
        "ellipse",
    )
    m = c.medium
    assert (m.E1, m.E2, m.E3, m.G) == (10.0, 20.0, 190.0, 60.0)
    assert (m.nu1, m.nu2, m.nu3) == (0.1, 0.1, 0.3)
    assert (m.eps_stage2, m.eps_stage3, m.capa, m.thickness) == (-0.45, -0.80, 1.0, 0.016)
    assert m.stage2_half_angle is None and m.stage3_half_angle is None
    assert c.medium_parameters() == TransitionMediumParameters()
    assert m.parameters() == TransitionMediumParameters()
    lo = c.loading
    assert lo.max_elongation == 0.25
    # the default levels are the thesis' 10/15/20/25/30 % up to max_elongation
    assert lo.output_levels == (0.10, 0.15, 0.20, 0.25)
    assert (lo.initial_step, lo.min_step, lo.max_step) == (0.005, 1e-4, 0.02)
    s = c.solver
    assert (s.max_iterations, s.rtol, s.atol, s.mip) == (30, 1e-9, 1e-9, True)
    assert (s.min_qp_jacobian, s.growth, s.cutback, s.easy_iterations) == (0.01, 1.5, 0.5, 5)
    assert s.stage_passes == 4
    assert s.petsc_options == {}
    o = c.output
    assert (o.fields, o.plots, o.field_format, o.every) == (True, True, "vtx", 1)
    assert CASES["bias-extension"] is BiasExtensionCase


def test_tow_area_assumes_an_ellipse_by_default():
    # π/4 · 0.21 · 0.016 = 2.6389e-3 in²; a rectangle 0.21 · 0.016 = 3.36e-3 in²
    assert TowConfig().area == pytest.approx(2.639e-3, rel=1e-3)
    assert TowConfig().area == pytest.approx(math.pi / 4 * 0.21 * 0.016, rel=1e-15)
    assert TowConfig(section="rectangle").area == pytest.approx(3.36e-3, rel=1e-15)


def test_levels_include_max_elongation_sorted_and_unique():
    assert LoadingConfig().levels() == [0.10, 0.15, 0.20, 0.25]
    assert LoadingConfig(max_elongation=0.3).levels() == [0.10, 0.15, 0.20, 0.25, 0.3]
    assert LoadingConfig(output_levels=[], max_elongation=0.2).levels() == [0.2]


def test_models_are_frozen():
    c = BiasExtensionCase()
    with pytest.raises(ValidationError):
        c.mesh.length = 3.0  # type: ignore[misc]


def test_thresholds_from_jamming_angles():
    # BRIEF §3: read as log strains from θ0 = 45°, -0.45 and -0.80 are 26.8° and 18.5°.
    c = load_case(
        NAME, overrides=["medium.stage2_half_angle=26.8", "medium.stage3_half_angle=18.5"]
    )
    p = c.medium_parameters()
    assert p.eps_stage2 == pytest.approx(-0.45, abs=2e-3)
    assert p.eps_stage3 == pytest.approx(-0.80, abs=2e-3)
    # one angle: its threshold from the angle, the other as given
    p = load_case(NAME, overrides=["medium.stage2_half_angle=30"]).medium_parameters()
    assert p.eps_stage2 == pytest.approx(math.log(math.sin(math.radians(30)) / math.sqrt(0.5)))
    assert p.eps_stage3 == -0.80


def test_thresholds_from_angles_use_the_mesh_fiber_angle():
    # θ0 = 30°: hy = 0.25 tan 30°, 6 rows. e_y(20°) = ln(sin 20° / sin 30°).
    width = 6 * 0.25 * math.tan(math.radians(30.0))
    c = BiasExtensionCase.model_validate(
        {
            "mesh": {"length": 2.0, "width": width, "cell": 0.25, "fiber_angle": 30.0},
            "medium": {"stage2_half_angle": 20.0, "stage3_half_angle": 10.0},
        }
    )
    e2 = math.log(math.sin(math.radians(20.0)) / math.sin(math.radians(30.0)))
    assert c.medium_parameters().eps_stage2 == pytest.approx(e2, rel=1e-12)
    with pytest.raises(InputError) as ei:  # 35° is not below θ0 = 30°
        BiasExtensionCase.model_validate(
            {
                "mesh": {"length": 2.0, "width": width, "cell": 0.25, "fiber_angle": 30.0},
                "medium": {"stage2_half_angle": 35.0},
            }
        )
    assert "mesh.fiber_angle = 30" in assert_one_error(ei, "medium.stage2_half_angle")


# --- bad inputs: one InputError, one line, the dotted field first ---------------------


BAD = [
    # mesh
    ({"mesh": {"length": -1.0}}, "mesh.length"),
    ({"mesh": {"length": 0}}, "mesh.length"),
    ({"mesh": {"length": "16"}}, "mesh.length"),
    ({"mesh": {"length": NAN}}, "mesh.length"),
    ({"mesh": {"width": INF}}, "mesh.width"),
    ({"mesh": {"cell": 0.17}}, "mesh.cell"),  # 16 / 0.17 = 94.1 cells
    ({"mesh": {"cell": 0.5, "width": 7.75}}, "mesh.cell"),  # 7.75 / 0.5 = 15.5 rows
    ({"mesh": {"fiber_angle": 90.0}}, "mesh.fiber_angle"),
    ({"mesh": {"fiber_angle": 0}}, "mesh.fiber_angle"),
    ({"mesh": {"fiber_angle": True}}, "mesh.fiber_angle"),
    ({"mesh": {"cel": 0.2}}, "mesh.cel"),
    ({"mesh": 3}, "mesh"),
    # tows
    ({"tows": {"E": 0.0}}, "tows.E"),
    ({"tows": {"thickness": -0.016}}, "tows.thickness"),
    ({"tows": {"width": "wide"}}, "tows.width"),
    ({"tows": {"section": "circle"}}, "tows.section"),
    # medium
    ({"medium": {"E1": -10.0}}, "medium.E1"),
    ({"medium": {"nu3": 0.5}}, "medium.nu3"),
    ({"medium": {"G": 0.0}}, "medium.G"),
    ({"medium": {"E3": NAN}}, "medium.E3"),
    ({"medium": {"eps_stage2": 0.1}}, "medium.eps_stage2"),
    ({"medium": {"eps_stage3": -0.3}}, "medium.eps_stage3"),  # thresholds out of order
    ({"medium": {"capa": 1.5}}, "medium.capa"),
    ({"medium": {"stage2_half_angle": 26.8, "eps_stage2": -0.45}}, "medium.eps_stage2"),
    ({"medium": {"stage3_half_angle": 18.5, "eps_stage3": -0.8}}, "medium.eps_stage3"),
    ({"medium": {"stage2_half_angle": 50.0}}, "medium.stage2_half_angle"),  # above θ0
    ({"medium": {"stage2_half_angle": 90.0}}, "medium.stage2_half_angle"),
    (
        {"medium": {"stage2_half_angle": 15.0, "stage3_half_angle": 20.0}},
        "medium.stage3_half_angle",
    ),
    ({"medium": {"stage2_half_angle": 15.0}}, "medium.eps_stage3"),  # e(15°) < -0.80
    ({"medium": {"thickness": "thin"}}, "medium.thickness"),
    # loading
    ({"loading": {"max_elongation": 1.5}}, "loading.max_elongation"),
    ({"loading": {"max_elongation": 0.0}}, "loading.max_elongation"),
    ({"loading": {"max_elongation": NAN}}, "loading.max_elongation"),
    ({"loading": {"output_levels": [0.1, 0.3]}}, "loading.output_levels[1]"),  # > 0.25
    ({"loading": {"output_levels": [0.2, 0.1]}}, "loading.output_levels[1]"),
    ({"loading": {"output_levels": [0.1, 0.1]}}, "loading.output_levels[1]"),
    ({"loading": {"output_levels": [-0.1]}}, "loading.output_levels[0]"),
    ({"loading": {"output_levels": [0.1, "0.2"]}}, "loading.output_levels[1]"),
    ({"loading": {"output_levels": 0.1}}, "loading.output_levels"),
    (
        {"loading": {"max_elongation": 0.2, "output_levels": [0.1, 0.25]}},
        "loading.output_levels[1]",
    ),  # a level above max_elongation (default levels above it are dropped instead)
    ({"loading": {"initial_step": 0.05}}, "loading.initial_step"),  # > max_step
    ({"loading": {"initial_step": 1e-6, "min_step": 1e-5}}, "loading.min_step"),  # > initial
    ({"loading": {"min_step": 0.01}}, "loading.min_step"),  # > initial_step
    ({"loading": {"max_step": 0.001}}, "loading.max_step"),  # < initial_step
    ({"loading": {"max_step": 0.3}}, "loading.max_step"),  # > max_elongation
    ({"loading": {"min_step": -1e-5}}, "loading.min_step"),
    # solver
    ({"solver": {"max_iterations": 0}}, "solver.max_iterations"),
    ({"solver": {"max_iterations": 2.5}}, "solver.max_iterations"),
    ({"solver": {"max_iterations": 30.0}}, "solver.max_iterations"),
    ({"solver": {"rtol": 1.0}}, "solver.rtol"),
    ({"solver": {"atol": -1e-9}}, "solver.atol"),
    ({"solver": {"mip": "yes"}}, "solver.mip"),
    ({"solver": {"mip": 1}}, "solver.mip"),
    ({"solver": {"min_qp_jacobian": 1.0}}, "solver.min_qp_jacobian"),
    ({"solver": {"growth": 1.0}}, "solver.growth"),
    ({"solver": {"cutback": 0.0}}, "solver.cutback"),
    ({"solver": {"easy_iterations": 0}}, "solver.easy_iterations"),
    ({"solver": {"petsc_options": {"ksp_type": {"a": 1}}}}, "solver.petsc_options.ksp_type"),
    ({"solver": {"petsc_options": {"ksp_rtol": NAN}}}, "solver.petsc_options.ksp_rtol"),
    ({"solver": {"petsc_options": {"-ksp_type": "cg"}}}, "solver.petsc_options"),
    ({"solver": {"petsc_options": ["ksp_type"]}}, "solver.petsc_options"),
    # output
    ({"output": {"field_format": "vtk"}}, "output.field_format"),
    ({"output": {"every": 0}}, "output.every"),
    ({"output": {"fields": 1}}, "output.fields"),
    ({"output": {"plot": True}}, "output.plot"),
    # top level
    ({"foo": 1}, "foo"),
    ({"case": "drape"}, "case"),
]


@pytest.mark.parametrize(("data", "field"), BAD, ids=[f"{f}-{i}" for i, (_, f) in enumerate(BAD)])
def test_bad_input_is_one_line_naming_the_field(data, field):
    with pytest.raises(InputError) as ei:
        BiasExtensionCase.model_validate(data)
    assert_one_error(ei, field)


def test_messages_state_value_and_range():
    with pytest.raises(InputError) as ei:
        load_case(NAME, overrides=["loading.max_elongation=1.5"])
    assert str(ei.value) == (
        "loading.max_elongation: 1.5 must be in (0, 1] (fraction of the specimen length)"
    )
    with pytest.raises(InputError) as ei:
        load_case(NAME, overrides=["mesh.cel=0.2"])
    assert str(ei.value) == "mesh.cel: unknown key; allowed keys: cell, fiber_angle, length, width"
    with pytest.raises(InputError) as ei:
        BiasExtensionCase.model_validate({"foo": 1})
    assert (
        "allowed keys: case, explicit, loading, medium, mesh, model, output, solver, tows"
        in str(ei.value)
    )
    with pytest.raises(InputError) as ei:
        BiasExtensionCase.model_validate({"mesh": {"cell": 0.17}})
    assert "must divide it exactly" in assert_one_error(ei, "mesh.cell")
    with pytest.raises(InputError) as ei:
        BiasExtensionCase.model_validate({"medium": {"eps_stage3": -0.3}})
    assert "-0.3 must be in (-inf, eps_stage2 = -0.45)" in str(ei.value)
    with pytest.raises(InputError) as ei:
        BiasExtensionCase.model_validate({"solver": {"max_iterations": 2.5}})
    assert "2.5 is not an integer: must be an integer >= 1" in str(ei.value)


@pytest.mark.parametrize(
    ("model", "kwargs", "field"),
    [
        (MeshConfig, {"length": -1.0}, "mesh.length"),
        (MeshConfig, {"cell": 0.17}, "mesh.cell"),
        (TowConfig, {"E": "stiff"}, "tows.E"),
        (MediumConfig, {"eps_stage3": -0.1}, "medium.eps_stage3"),
        (LoadingConfig, {"max_elongation": 1.5}, "loading.max_elongation"),
        (SolverConfig, {"rtol": NAN}, "solver.rtol"),
        (OutputConfig, {"every": 0}, "output.every"),
        (OutputConfig, {"evry": 2}, "output.evry"),
    ],
)
def test_sections_built_directly_name_the_same_field(model, kwargs, field):
    with pytest.raises(InputError) as ei:
        model(**kwargs)
    assert_one_error(ei, field)


def test_input_error_pickles_for_mpi():
    with pytest.raises(InputError) as ei:
        BiasExtensionCase.model_validate({"mesh": {"cell": 0.17}})
    e2 = pickle.loads(pickle.dumps(ei.value))
    assert isinstance(e2, InputError) and str(e2) == str(ei.value)


# --- files -----------------------------------------------------------------------------


def test_file_then_overrides(shared_tmp, comm):
    path = write_toml(
        shared_tmp,
        "ok",
        'case = "bias-extension"\n[mesh]\nlength = 8\n[loading]\nmax_elongation = 0.3\n'
        "[solver.petsc_options]\nksp_type = 'preonly'\n",
        comm,
    )
    c = load_case(
        NAME,
        config=path,
        overrides=[
            "loading.max_elongation=0.2",
            "loading.output_levels=[0.1, 0.2]",
            "loading.max_elongation=0.22",  # later wins
            "solver.petsc_options.pc_type=lu",
        ],
    )
    assert c.mesh.length == 8.0 and c.mesh.width == 8.0
    assert c.loading.max_elongation == 0.22
    assert c.loading.levels() == [0.1, 0.2, 0.22]
    assert c.solver.petsc_options == {"ksp_type": "preonly", "pc_type": "lu"}


def test_file_errors(shared_tmp, comm):
    syntax = write_toml(shared_tmp, "syntax", "[mesh]\nlength = 8.0\n[loading\n", comm)
    with pytest.raises(InputError) as ei:
        load_case(NAME, config=syntax)
    text = assert_one_error(ei, str(syntax))
    assert "TOML syntax error" in text and "line 3" in text and "column" in text

    missing = Path(shared_tmp) / f"missing-rank{comm.rank}.toml"
    with pytest.raises(InputError) as ei:
        load_case(NAME, config=missing)
    assert "no such file" in assert_one_error(ei, str(missing))

    with pytest.raises(InputError) as ei:  # a directory where a file should be
        load_case(NAME, config=shared_tmp)
    assert "is a directory" in assert_one_error(ei, str(shared_tmp))

    binary = Path(shared_tmp) / f"binary-rank{comm.rank}.toml"
    binary.write_bytes(b"\xff\xfe[mesh]\n")
    with pytest.raises(InputError) as ei:
        load_case(NAME, config=binary)
    assert "UTF-8" in assert_one_error(ei, str(binary))

    other = write_toml(shared_tmp, "drape", 'case = "drape"\n', comm)
    with pytest.raises(InputError) as ei:
        load_case(NAME, config=other)
    assert "does not match" in assert_one_error(ei, "case")

    unknown = write_toml(shared_tmp, "unknown", "[meshes]\nlength = 8.0\n", comm)
    with pytest.raises(InputError) as ei:
        load_case(NAME, config=unknown)
    assert_one_error(ei, "meshes")

    section = write_toml(shared_tmp, "section", "[loading]\nmax_elongation = 2\n", comm)
    with pytest.raises(InputError) as ei:
        load_case(NAME, config=section)
    assert_one_error(ei, "loading.max_elongation")


def test_unknown_case_name():
    with pytest.raises(InputError) as ei:
        load_case("double-dome")
    assert "bias-extension" in assert_one_error(ei, "case")


# --- --set -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("item", "keys", "value"),
    [
        ("loading.max_elongation=0.3", ["loading", "max_elongation"], 0.3),
        ("solver.max_iterations=12", ["solver", "max_iterations"], 12),
        ("solver.mip=false", ["solver", "mip"], False),
        ("output.field_format=xdmf", ["output", "field_format"], "xdmf"),
        ('output.field_format="xdmf"', ["output", "field_format"], "xdmf"),
        ("loading.output_levels=[0.1, 0.2]", ["loading", "output_levels"], [0.1, 0.2]),
        ("mesh.cell=1/6", ["mesh", "cell"], 1 / 6),
        (" mesh . length = 1e1 ", ["mesh", "length"], 10.0),
        ("solver.petsc_options.ksp_type=gmres", ["solver", "petsc_options", "ksp_type"], "gmres"),
        ("mesh={length=8.0}", ["mesh"], {"length": 8.0}),
        ("a=b=c", ["a"], "b=c"),
    ],
)
def test_parse_set(item, keys, value):
    k, v = parse_set(item)
    assert k == keys
    assert v == value and type(v) is type(value)


@pytest.mark.parametrize("item", ["nothing", "=0.3", "loading..max_elongation=0.3", ".x=1"])
def test_bad_set_syntax(item):
    with pytest.raises(InputError) as ei:
        parse_set(item)
    assert_one_error(ei, "--set")
    with pytest.raises(InputError) as ei:
        load_case(NAME, overrides=[item])
    assert_one_error(ei, "--set")


@pytest.mark.parametrize(
    ("item", "field"),
    [
        ("mesh.cel=0.2", "mesh.cel"),
        ("meshes.cell=0.2", "meshes"),
        ("mesh.cell.x=1", "mesh.cell.x"),
        ("solver.petsc_options.ksp_type.x=1", "solver.petsc_options.ksp_type.x"),
        ("case=drape", "case"),
        ("output.every=2.0", "output.every"),
        ("solver.mip=True", "solver.mip"),  # not TOML: the string "True"
        ("mesh.length=", "mesh.length"),
    ],
)
def test_bad_set_key_or_value(item, field):
    with pytest.raises(InputError) as ei:
        load_case(NAME, overrides=[item])
    assert_one_error(ei, field)


def test_set_applies_types():
    c = load_case(
        NAME,
        overrides=[
            "solver.max_iterations=12",
            "solver.mip=false",
            "output.field_format=xdmf",
            "solver.rtol=1e-8",
            "mesh.cell=1/3",
            "tows.E=1e7",  # an int-valued float
            "medium.E1=10",  # an int for a real: accepted, stored as a float
        ],
    )
    assert c.solver.max_iterations == 12 and type(c.solver.max_iterations) is int
    assert c.solver.mip is False
    assert c.output.field_format == "xdmf"
    assert c.mesh.spec().nx == 48
    assert type(c.medium.E1) is float


# --- TOML round trip -------------------------------------------------------------------


def _round_trip(case, directory):
    text = case_to_toml(case)
    path = Path(directory) / "case.toml"
    path.write_text(text, encoding="utf-8")
    back = load_case(case.case, config=path)
    assert back == case, text
    json.dumps(case_to_dict(case), allow_nan=False)
    return text


def test_round_trip_defaults_and_angles(shared_tmp, comm):
    d = Path(shared_tmp) / f"rt-{comm.rank}"
    d.mkdir()
    text = _round_trip(BiasExtensionCase(), d)
    assert "[solver.petsc_options]" in text and "cell = 0.16666666666666666" in text
    c = load_case(
        NAME,
        overrides=[
            "medium.stage2_half_angle=26.8",
            "solver.petsc_options={ksp_type='preonly', pc_factor_mat_solver_type='mumps'}",
            "solver.petsc_options.snes_max_it=3",
            "solver.petsc_options.snes_ksp_ew=true",
            "solver.petsc_options.ksp_rtol=1e-12",
        ],
    )
    text = _round_trip(c, d)
    assert "eps_stage2" not in text  # set by the angle, not written
    assert "stage3_half_angle" not in text  # unset
    dumped = case_to_dict(c)
    assert dumped["medium"]["stage3_half_angle"] is None
    assert dumped["loading"]["output_levels"] == [0.1, 0.15, 0.2, 0.25]


_names = st.from_regex(r"[A-Za-z0-9_]{1,12}", fullmatch=True)
_petsc_values = st.one_of(
    st.text(max_size=8),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=False, allow_infinity=False),
    st.booleans(),
)


@st.composite
def cases(draw):
    nx, ny = draw(st.integers(1, 60)), draw(st.integers(1, 60))
    cell = draw(st.floats(0.01, 2.0))
    theta = draw(st.floats(5.0, 85.0))
    top = draw(st.floats(0.01, 1.0))
    levels = sorted(set(draw(st.lists(st.floats(1e-3, 1.0), max_size=5))))
    levels = [x for x in levels if x <= top]
    steps = sorted(draw(st.lists(st.floats(1e-6, 1.0), min_size=3, max_size=3)))
    steps = [min(s, top) for s in steps]
    medium = {
        "E1": draw(st.floats(0.1, 1e3)),
        "nu3": draw(st.floats(-0.99, 0.49)),
        "capa": draw(st.floats(0.01, 1.0)),
    }
    if draw(st.booleans()):
        t2 = draw(st.floats(0.3, 0.95)) * theta
        medium["stage2_half_angle"] = t2
        medium["stage3_half_angle"] = draw(st.floats(0.1, 0.9)) * t2
    else:
        e2 = draw(st.floats(-2.0, -0.01))
        medium["eps_stage2"] = e2
        medium["eps_stage3"] = e2 - draw(st.floats(0.01, 1.0))
    data = {
        "mesh": {
            "length": nx * cell,
            "width": ny * cell * math.tan(math.radians(theta)),
            "cell": cell,
            "fiber_angle": theta,
        },
        "tows": {
            "E": draw(st.floats(1.0, 1e9)),
            # no wider than the tow spacing 2 · cell · sin(theta) (config._check_tows_fit)
            "width": draw(st.floats(0.01, 1.0)) * 2 * cell * math.sin(math.radians(theta)),
            "section": draw(st.sampled_from(["ellipse", "rectangle"])),
        },
        "medium": medium,
        "loading": {
            "max_elongation": top,
            "output_levels": levels,
            "min_step": steps[0],
            "initial_step": steps[1],
            "max_step": steps[2],
        },
        "solver": {
            "max_iterations": draw(st.integers(1, 10**6)),
            "rtol": draw(st.floats(1e-300, 0.99)),
            "mip": draw(st.booleans()),
            "growth": draw(st.floats(1.0001, 1e3)),
            "petsc_options": draw(st.dictionaries(_names, _petsc_values, max_size=4)),
        },
        "output": {
            "field_format": draw(st.sampled_from(["vtx", "xdmf"])),
            "every": draw(st.integers(1, 1000)),
            "plots": draw(st.booleans()),
        },
    }
    return BiasExtensionCase.model_validate(data)


@given(case=cases())
def test_round_trip_property(case):
    with tempfile.TemporaryDirectory() as d:  # this rank's own: no collective
        _round_trip(case, d)


# --- property tests of the validation --------------------------------------------------


@given(
    nx=st.integers(1, 300),
    ny=st.integers(1, 300),
    cell=st.floats(0.01, 2.0),
    theta=st.floats(1.0, 89.0),
)
def test_valid_mesh_never_raises(nx, ny, cell, theta):
    width = ny * cell * math.tan(math.radians(theta))
    m = MeshConfig(length=nx * cell, width=width, cell=cell, fiber_angle=theta)
    assert (m.spec().nx, m.spec().ny) == (nx, ny)


_not_positive_real = st.one_of(
    st.floats(max_value=0.0),
    st.sampled_from([NAN, INF, -INF]),
    st.text(max_size=3),
    st.booleans(),
    st.none(),
    st.lists(st.floats(0.1, 1.0), max_size=2),
)
_bad_angle = st.one_of(
    st.floats(max_value=0.0), st.floats(min_value=90.0), st.sampled_from([NAN, "45"])
)


@given(
    nx=st.integers(1, 100),
    ny=st.integers(1, 100),
    cell=st.floats(0.01, 2.0),
    theta=st.floats(1.0, 89.0),
    broken=st.sets(
        st.sampled_from(["length", "width", "cell", "fiber_angle", "divide"]), min_size=1
    ),
    data=st.data(),
)
def test_invalid_mesh_names_the_first_bad_field(nx, ny, cell, theta, broken, data):
    kw = {
        "length": nx * cell,
        "width": ny * cell * math.tan(math.radians(theta)),
        "cell": cell,
        "fiber_angle": theta,
    }
    if "divide" in broken:  # not a whole number of cells along the length
        kw["length"] = (nx + data.draw(st.floats(0.01, 0.99))) * cell
    for name in ("length", "width", "cell"):
        if name in broken:
            kw[name] = data.draw(_not_positive_real)
    if "fiber_angle" in broken:
        kw["fiber_angle"] = data.draw(_bad_angle)
    # pydantic checks the fields in order, the checkerboard only once they are all valid
    first = next((n for n in ("length", "width", "cell", "fiber_angle") if n in broken), "cell")
    with pytest.raises(InputError) as ei:
        MeshConfig(**kw)
    assert_one_error(ei, f"mesh.{first}")


#: the two loadings' validators are one (``config._LoadPath``): what each runs to, and
#: that field's upper bound (None: none)
LOADINGS = {
    "bias": (LoadingConfig, "max_elongation", 1.0),
    "drape": (DrapeLoadingConfig, "max_penetration", None),
}


def _loading_oracle(d, top_name="max_elongation", top_max=1.0):
    """The dotted field a loading must report for ``d`` (all keys given), or None."""

    def real(v):
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

    top = d[top_name]
    if not (real(top) and 0 < top and (top_max is None or top <= top_max)):
        return f"loading.{top_name}"
    levels = d["output_levels"]
    for i, x in enumerate(levels):
        if not (real(x) and x > 0):
            return f"loading.output_levels[{i}]"
    for name in ("initial_step", "min_step", "max_step"):
        if not (real(d[name]) and d[name] > 0):
            return f"loading.{name}"
    for i in range(1, len(levels)):
        if not levels[i] > levels[i - 1]:
            return f"loading.output_levels[{i}]"
    for i, x in enumerate(levels):
        if x > top:
            return f"loading.output_levels[{i}]"
    if not d["max_step"] <= top:
        return "loading.max_step"
    if not d["initial_step"] <= d["max_step"]:
        return "loading.initial_step"
    if not d["min_step"] <= d["initial_step"]:
        return "loading.min_step"
    return None


_maybe_real = st.one_of(
    st.floats(1e-6, 1.0), st.floats(1e-6, 1.0), st.floats(-1.0, 2.0), _not_positive_real
)


@pytest.mark.parametrize("kind", sorted(LOADINGS))
@given(
    top=_maybe_real,
    d=st.fixed_dictionaries(
        {
            "output_levels": st.lists(st.one_of(st.floats(-0.1, 1.1), _maybe_real), max_size=5),
            "initial_step": _maybe_real,
            "min_step": _maybe_real,
            "max_step": _maybe_real,
        }
    ),
)
def test_loading_validation_matches_the_rules(kind, top, d):
    model, top_name, top_max = LOADINGS[kind]
    d = {top_name: top, **d}
    expected = _loading_oracle(d, top_name, top_max)
    if expected is None:
        lo = model(**d)
        assert lo.levels()[-1] == getattr(lo, top_name)
    else:
        with pytest.raises(InputError) as ei:
            model(**d)
        assert_one_error(ei, expected)


@pytest.mark.parametrize("kind", sorted(LOADINGS))
@given(
    top=st.floats(1e-3, 1.0),
    levels=st.lists(st.floats(1e-4, 1.0), max_size=6),
    steps=st.lists(st.floats(1e-7, 1.0), min_size=3, max_size=3),
)
def test_valid_loading_never_raises(kind, top, levels, steps):
    model, top_name, _ = LOADINGS[kind]
    levels = sorted({x for x in levels if x <= top})
    lo_step, mid, hi = sorted(min(s, top) for s in steps)
    lo = model(
        **{top_name: top},
        output_levels=levels,
        min_step=lo_step,
        initial_step=mid,
        max_step=hi,
    )
    assert lo.levels() == sorted({*levels, top})


@pytest.mark.parametrize(
    ("kind", "given", "field", "says"),
    [
        # the field the user set is named, of an out-of-order pair, with its whole range
        ("drape", {"max_penetration": 0.05, "max_step": 0.1}, "max_step",
         "0.1 in must be in [initial_step = 0.02 in, max_penetration = 0.05 in]"),
        ("drape", {"max_step": 0.01}, "max_step",
         "0.01 in must be in [initial_step = 0.02 in, max_penetration = 2.5 in]"),
        ("drape", {"max_penetration": 0.2, "output_levels": [0.1, 0.5]}, "output_levels[1]",
         "0.5 in must be in (0, max_penetration = 0.2 in]"),
        ("drape", {"max_penetration": 0.01, "max_step": 0.005, "output_levels": [0.1]},
         "output_levels[0]", "0.1 in must be in (0, max_penetration = 0.01 in]"),
        ("bias", {"max_elongation": 0.05, "max_step": 0.1}, "max_step",
         "0.1 must be in [initial_step = 0.005, max_elongation = 0.05]"),
    ],
)  # fmt: skip
def test_a_loading_error_names_the_field_set_and_its_range(kind, given, field, says):
    model, _, _ = LOADINGS[kind]
    with pytest.raises(InputError) as ei:
        model(**given)
    assert ei.value.field == f"loading.{field}"
    assert ei.value.message.startswith(says)


def test_drape_defaults_are_the_thesis_hemisphere_case():
    from dolfinx_preform.config import DrapeCase

    c = load_case("drape")
    assert c == DrapeCase() and CASES["drape"] is DrapeCase
    spec = c.mesh.spec()
    assert (spec.nx, spec.ny, spec.num_quads) == (48, 48, 2304)  # 2304 shells (BRIEF §4)
    t = c.tools
    assert (t.punch_radius, t.holder_size, t.holder_opening) == (2.0, 10.0, 6.0)
    assert c.loading.max_penetration == 2.5
    assert c.loading.output_levels == (0.25, 1.0, 2.25, 2.5)  # the thesis' shapes + the end
    assert c.tows.compression_ratio == 0.0  # dry tows go slack in compression
    assert t.friction == 0.0  # free to slide between the plates
    assert (t.friction_law, t.stick_length) == ("stick_slip", 1e-3)  # when friction is set
    assert t.contact_smoothing == 0.0  # the kinked penalty unless asked


@pytest.mark.parametrize(
    "key, value, field",
    [
        ("tools.holder_opening", "3", "tools.holder_opening"),  # narrower than the punch
        ("tools.holder_size", "7", "tools.holder_size"),  # smaller than the blank
        ("tools.punch_radius", "-1", "tools.punch_radius"),
        ("tows.compression_ratio", "1.5", "tows.compression_ratio"),
        ("loading.max_penetration", "0", "loading.max_penetration"),
        ("loading.max_step", "5", "loading.max_step"),
        ("tools.friction", "-0.1", "tools.friction"),
        ("tools.friction_law", "dry", "tools.friction_law"),
        ("tools.stick_length", "0", "tools.stick_length"),
        ("tools.contact_smoothing", "-1e-4", "tools.contact_smoothing"),
        ("tools.contact_smoothing", "0.016", "tools.contact_smoothing"),  # a tow's thickness
        ("solver.lagged_tangent", "shell", "solver.lagged_tangent"),
        ("solver.contact_step_limit", "-1e-4", "solver.contact_step_limit"),
        ("tools.punch", "1", "tools.punch"),
    ],
)
def test_bad_drape_inputs_name_the_field(key, value, field):
    with pytest.raises(InputError) as e:
        load_case("drape", overrides=[f"{key}={value}"])
    assert e.value.field == field, str(e.value)


@pytest.mark.parametrize(
    ("name", "data", "field", "says"),
    [
        # the tow spacing is 2 · cell · sin(fiber_angle): 0.2357 in at cell 1/6 and 45°
        ("bias-extension", {"tows": {"width": 0.3}}, "tows.width", "must be in (0, 0.2357] in"),
        ("drape", {"tows": {"width": 0.24}}, "tows.width", "must be in (0, 0.2357] in"),
        ("drape", {"mesh": {"cell": 0.125}}, "mesh.cell", "must be >= tows.width / (2 sin"),
        # 20°: the spacing 2 · 0.25 · sin 20° = 0.171 in; 0.21 in needs asin(0.42) = 24.83°
        (
            "bias-extension",
            {"mesh": {"length": 2.0, "width": 8 * 0.25 * math.tan(math.radians(20.0)),
                      "cell": 0.25, "fiber_angle": 20.0}},
            "mesh.cell",  # the cell was changed too: it is named first
            "must be >= tows.width / (2 sin(fiber_angle)) = 0.307 in",
        ),
        (
            "bias-extension",
            {"mesh": {"length": 16.0, "width": 48 / 6 * math.tan(math.radians(20.0)),
                      "fiber_angle": 20.0}},
            "mesh.fiber_angle",
            "must be in [asin(tows.width / (2 · cell)) = 39.06, 90) deg",
        ),
    ],
)  # fmt: skip
def test_a_tow_wider_than_its_spacing_names_the_field_changed(name, data, field, says):
    with pytest.raises(InputError) as ei:
        CASES[name].model_validate(data)
    assert_one_error(ei, field)
    assert says in ei.value.message


def test_tows_as_wide_as_their_spacing_fit():
    spacing = 2 * 0.25 * math.sin(math.radians(45.0))
    case = CASES["bias-extension"].model_validate(
        {"mesh": {"cell": 0.25}, "tows": {"width": spacing}}
    )
    assert case.tows.width == spacing


@given(x=st.floats(1e-9, 1e9), up=st.booleans())
def test_a_printed_bound_is_itself_allowed(x, up):
    """The range an error prints is rounded towards its allowed side (config._bound): a
    lower bound up, an upper bound down, to 4 significant digits."""
    from dolfinx_preform.config import _bound

    b = float(_bound(x, up))
    assert (b >= x) if up else (b <= x)
    assert abs(b - x) <= 1.001e-3 * x


def test_the_widest_tow_an_error_prints_fits():
    with pytest.raises(InputError) as ei:
        CASES["drape"].model_validate({"tows": {"width": 0.3}})
    widest = float(ei.value.message.split("must be in (0, ")[1].split("]")[0])
    assert CASES["drape"].model_validate({"tows": {"width": widest}}).tows.width == widest


@pytest.mark.parametrize(
    ("file_keys", "sets", "field"),
    [
        # the user's case file narrows the tows, the command line then shrinks the cell:
        # the cell was changed last (before, the width was named: it differs from its
        # default, and the validator could not tell the file from the command line)
        ({"tows": {"width": 0.1}}, ["mesh.cell=1/16"], "mesh.cell"),
        ({"mesh": {"cell": 0.125}}, [], "mesh.cell"),
        ({"mesh": {"cell": 0.125}}, ["tows.width=0.2"], "tows.width"),
        # in the order given on the command line
        ({}, ["tows.width=0.3", "mesh.cell=1/8"], "mesh.cell"),
        ({}, ["mesh.cell=1/8", "tows.width=0.3"], "tows.width"),
        # a key set to the value it already had is no change (the shipped case files
        # write out every default)
        ({"tows": {"width": 0.21}}, ["mesh.cell=1/8"], "mesh.cell"),
        ({}, ["mesh.cell=1/8", "tows.width=0.21"], "mesh.cell"),
        # two changed by one source: the width before the cell, the cell before the angle
        # (the order of the rule before the sources were told apart)
        ({"tows": {"width": 0.25}, "mesh": {"cell": 0.125}}, [], "tows.width"),
        # cell 1/4 in at atan(1/4) = 14.04 deg: cells of 1/4 × 1/16 in, the spacing
        # 2 · 0.25 · sin(14.04 deg) = 0.121 in; an angle of 24.8 deg would fit
        (
            {},
            [f"mesh={{cell = 0.25, fiber_angle = {math.degrees(math.atan(0.25))!r}}}"],
            "mesh.cell",
        ),
    ],
)
@pytest.mark.parametrize("name", ["bias-extension", "drape"])
def test_a_tow_that_does_not_fit_names_the_key_changed_last(tmp_path, name, file_keys, sets, field):
    from dolfinx_preform.cases.registry import resolve_case

    path = tmp_path / "case.toml"
    lines = [f'case = "{name}"']
    for table, values in file_keys.items():
        lines += [f"[{table}]", *(f"{k} = {v!r}" for k, v in values.items())]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as ei:
        resolve_case(name, config=path, overrides=sets)
    assert_one_error(ei, field)
    assert "the tow spacing" in ei.value.message
    if field == "tows.width":  # the widest tow it prints fits (a cell must also divide)
        widest = ei.value.message.split("must be in (0, ")[1].split("]")[0]
        case = resolve_case(name, config=path, overrides=[*sets, f"tows.width={widest}"])
        assert case.tows.width == float(widest)


@pytest.mark.parametrize(
    ("sets", "field", "says"),
    [
        # before: "tools.holder_opening: 6.0 must be in (2 · punch_radius = 10.0,
        # holder_size = 10.0) in", an empty range naming a key the user had not touched
        (["tools.punch_radius=5"], "tools.punch_radius", "(0, tools.holder_opening / 2 = 3)"),
        # before: tools.holder_size named for the blank's length
        (["mesh.length=12"], "mesh.length", "(tools.holder_opening = 6, tools.holder_size = 10)"),
        (["mesh.width=5"], "mesh.width", "(tools.holder_opening = 6, tools.holder_size = 10)"),
        (["tools.holder_size=7"], "tools.holder_size", "> the blank's side = 8 in"),
        (["tools.holder_opening=9"], "tools.holder_opening", "(2 · tools.punch_radius = 4,"),
        (["tools.holder_opening=3"], "tools.holder_opening", "the blank's side = 8)"),
        # the key changed last, in the order given
        (["tools.holder_opening=5", "tools.punch_radius=2.6"], "tools.punch_radius", "= 2.5)"),
        (["tools.punch_radius=2.6", "tools.holder_opening=5"], "tools.holder_opening", "= 5.2,"),
        # a key whose range the others leave empty is passed over: with a 5 in punch no
        # opening fits the 8 in blank, so the punch is named though the opening came last
        (["tools.punch_radius=5", "tools.holder_opening=7"], "tools.punch_radius", "= 3.5)"),
        # no value of the key changed last fits: said so, with the keys to change too
        # (before this, "must be in (2 · tools.punch_radius = 10, the blank's side = 8)")
        (
            ["tools.punch_radius=5", "tools.holder_opening=11"],
            "tools.holder_opening",
            "no value fits, 2 · tools.punch_radius = 10 is not below the blank's side = 8 in",
        ),
        # both sides of a square blank out of place: the other one is named too
        (["mesh.length=5", "mesh.width=5"], "mesh.width", "; mesh.length = 5.0 in too)"),
        # a blank that is not square: which side bounds the holder
        (
            ["mesh.length=9", "tools.holder_size=8.5"],
            "tools.holder_size",
            "> the blank's longer side mesh.length = 9 in",
        ),
        # before the symmetry's own check, whose hint (a square blank) would not fit
        (["mesh.width=5", "solver.impose_symmetry=true"], "mesh.width", "(tools.holder_opening"),
    ],
)
def test_a_tool_size_out_of_place_names_the_key_changed_last(sets, field, says):
    with pytest.raises(InputError) as ei:
        load_case("drape", overrides=sets)
    assert_one_error(ei, field)
    assert says in ei.value.message, ei.value.message


def test_a_drape_size_just_inside_its_printed_range_is_accepted():
    with pytest.raises(InputError) as ei:
        load_case("drape", overrides=["tools.punch_radius=5"])
    top = float(ei.value.message.split("tools.holder_opening / 2 = ")[1].split(")")[0])
    case = load_case("drape", overrides=[f"tools.punch_radius={top * (1 - 1e-9)!r}"])
    assert case.tools.punch_radius < case.tools.holder_opening / 2
