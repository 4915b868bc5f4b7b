"""Checkpoint bookkeeping: which checkpoint counts, and which case may restart it."""

import json

import pytest

from dolfinx_preform.checkpoint import CHECKPOINT_DIR, FORMAT, check_same_case, find_checkpoint
from dolfinx_preform.config import case_to_dict, load_case
from dolfinx_preform.exceptions import InputError


def test_a_checkpoint_counts_once_its_meta_file_is_there(shared_tmp, comm):
    root = shared_tmp / CHECKPOINT_DIR
    if comm.rank == 0:
        (root / "step-000003").mkdir(parents=True)
        (root / "step-000003" / "meta.json").write_text(json.dumps({"format": FORMAT}))
        (root / "step-000006").mkdir()  # killed while writing it: rank files, no meta.json
        (root / "step-000006" / "rank-00000.npz").write_bytes(b"torn")
    comm.barrier()
    assert find_checkpoint(shared_tmp, comm).name == "step-000003"
    if comm.rank == 0:
        (root / "step-000003" / "meta.json").unlink()
    comm.barrier()
    with pytest.raises(InputError) as info:
        find_checkpoint(shared_tmp, comm)
    assert info.value.field == "--restart" and "holds no checkpoint" in str(info.value)


def test_the_first_changed_key_is_named():
    saved = {"case": case_to_dict(load_case("bias-extension"))}
    check_same_case(saved, case_to_dict(load_case("bias-extension")))
    # how often to checkpoint may change
    check_same_case(
        saved, case_to_dict(load_case("bias-extension", overrides=["output.checkpoint_every=1"]))
    )
    for change, field in [
        ("tows.E=1e7", None),  # the default value: no change
        ("tows.E=2e7", "tows.E"),
        ("solver.petsc_options.ksp_type=cg", "solver.petsc_options.ksp_type"),
        ("loading.output_levels=[0.1]", "loading.output_levels"),
    ]:
        now = case_to_dict(load_case("bias-extension", overrides=[change]))
        if field is None:
            check_same_case(saved, now)
            continue
        with pytest.raises(InputError) as info:
            check_same_case(saved, now)
        assert info.value.field == field
        assert "must be the same case" in str(info.value)
