"""The case registry and the shipped case files: complete, and equal to the built-in defaults."""

import re
import tomllib

import pytest

from dolfinx_preform.cases.registry import CASE_REGISTRY, case_entry, case_file, resolve_case
from dolfinx_preform.cli import main
from dolfinx_preform.config import CASES, case_to_dict, case_to_toml, load_case
from dolfinx_preform.exceptions import InputError

from ..conftest import REPO


def test_registry_and_schemas_name_the_same_cases():
    assert set(CASE_REGISTRY) == set(CASES)
    for name, entry in CASE_REGISTRY.items():
        assert callable(entry.run_function())
        for hook in (entry.replot_function(), entry.study_plot_function()):
            assert hook is None or callable(hook)
        assert case_file(name) == REPO / "demos" / entry.case_file


@pytest.mark.parametrize("name", sorted(CASE_REGISTRY))
def test_case_file_equals_the_built_in_defaults(name):
    from_file = load_case(name, config=case_file(name))
    built_in = load_case(name)
    assert from_file == built_in
    assert case_to_dict(from_file) == case_to_dict(built_in)
    assert case_to_toml(resolve_case(name)) == case_to_toml(built_in)


@pytest.mark.parametrize("name", sorted(CASE_REGISTRY))
def test_case_file_names_every_key(name):
    """Every key of the schema is in the file: set, or commented out with its default."""
    text = case_file(name).read_text()
    data = tomllib.loads(text)
    schema = CASES[name]
    section = None
    commented: dict[str | None, set[str]] = {}
    for line in text.splitlines():
        if m := re.match(r"\s*\[([\w.]+)\]", line):
            section = m.group(1)
        elif m := re.match(r"\s*#\s*(\w+)\s*=", line):
            commented.setdefault(section, set()).add(m.group(1))
    for key, info in schema.model_fields.items():
        sub = info.annotation
        if isinstance(sub, type) and hasattr(sub, "model_fields"):
            given = set(data.get(key, {})) | commented.get(key, set())
            missing = set(sub.model_fields) - given
            assert not missing, f"[{key}] lacks {sorted(missing)}"
        else:
            assert key in data


def test_derived_defaults_still_follow_their_keys():
    """The file leaves the derived keys commented: they follow max_elongation, and a
    jamming angle may replace a threshold."""
    case = resolve_case("bias-extension", overrides=["loading.max_elongation=0.05"])
    assert case.loading.output_levels == ()
    assert case.loading.max_step == 0.02 and case.loading.initial_step == 0.005
    case = resolve_case("bias-extension", overrides=["medium.stage2_half_angle=28"])
    assert case.medium.stage2_half_angle == 28.0
    # the drape imposes the symmetry where it exists (an implicit run on a square ±45°
    # blank), so the file leaves the key commented and the explicit drape runs from it
    assert resolve_case("drape").solver.impose_symmetry is True
    explicit = resolve_case("drape", overrides=["solver.method=explicit"])
    assert explicit.solver.impose_symmetry is False


def test_config_file_merges_over_the_case_file(shared_tmp, comm):
    path = shared_tmp / "mine.toml"
    if comm.rank == 0:
        path.write_text('case = "bias-extension"\n[medium]\nE1 = 12.5\n')
    comm.barrier()
    case = resolve_case("bias-extension", config=path, overrides=["medium.E2=30"])
    assert (case.medium.E1, case.medium.E2, case.mesh.cell) == (12.5, 30.0, 1 / 6)


def test_unknown_case():
    with pytest.raises(InputError, match="not a known case"):
        case_entry("drape-me")


def test_show_config_prints_the_case_file(capsys, comm):
    assert main(["show-config", "bias-extension"]) == 0
    out = capsys.readouterr().out
    if comm.rank == 0:
        assert out == case_to_toml(load_case("bias-extension"))


def test_the_clamped_drape_case_file_is_the_readme_thesis_command():
    """``demos/drape_clamped.toml`` (the drape demo's case) holds the ``--set`` keys of the
    README's faster thesis command, the one the records were measured with: both give the
    same case, and it is not the defaults."""
    lines = (REPO / "README.md").read_text(encoding="utf-8").splitlines()
    command = [s for s in lines if "--out runs/thesis_faster" in s and "--set" in s]
    assert len(command) == 1, command
    sets = re.findall(r"--set (\S+)", command[0])
    assert len(sets) == 10, sets
    from_file = resolve_case("drape", config=REPO / "demos" / "drape_clamped.toml")
    assert from_file == load_case("drape", overrides=sets)
    assert from_file != load_case("drape")
    assert from_file.tools.holder_pressure == 0.05 and from_file.solver.impose_symmetry
