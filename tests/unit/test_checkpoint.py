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


def test_the_medium_history_goes_through_its_own_snapshot(shared_tmp, comm):
    """Every array of the medium's ``snapshot()`` is checkpointed, a history variable
    added to it included, and comes back by key, ghost points too; from a checkpoint of
    any number of ranks (here: written on ``comm``, read back on every rank alone)."""
    import dataclasses

    import dolfinx.fem as fem
    import numpy as np
    from mpi4py import MPI

    from dolfinx_preform.cases.bias_extension import build_checkerboard
    from dolfinx_preform.checkpoint import (
        medium_arrays,
        qp_keys,
        read_arrays,
        read_meta,
        restore_medium,
        write_checkpoint,
    )
    from dolfinx_preform.geometry import CheckerboardSpec
    from dolfinx_preform.materials.transition_medium import MediumState, TransitionMedium

    @dataclasses.dataclass(frozen=True)
    class State:
        strain: np.ndarray
        stress: np.ndarray
        stage: np.ndarray
        extra: np.ndarray  # a history variable the law may gain

    class Medium(TransitionMedium):
        def __init__(self, mesh):
            super().__init__(mesh)
            self.extra = fem.Function(self.Q)

        def snapshot(self):
            s = super().snapshot()
            return State(s.strain, s.stress, s.stage, self.extra.x.array.copy())

        def restore(self, state):
            super().restore(MediumState(state.strain, state.stress, state.stage))
            self.extra.x.array[:] = state.extra

    def value(mesh, Q, bs):  # a function of the input cell and point: partition-free
        n = mesh.topology.index_map(2).size_local + mesh.topology.index_map(2).num_ghosts
        dofs = Q.dofmap.list[:n]
        orig = np.asarray(mesh.topology.original_cell_index[:n], float)
        out = np.zeros((Q.dofmap.index_map.size_local + Q.dofmap.index_map.num_ghosts, bs))
        for c in range(bs):
            out[dofs, c] = orig[:, None] * 10 + np.arange(dofs.shape[1]) + 0.125 * c
        return out.ravel()

    def expected(m):
        return {
            "strain": value(m.mesh, m.Q, 3),
            "stress": 2 * value(m.mesh, m.Q, 3),
            "stage": np.ones_like(value(m.mesh, m.Q, 1)),
            "extra": -value(m.mesh, m.Q, 1),
        }

    spec = CheckerboardSpec(4.0, 2.0, 0.5, 45.0)
    medium = Medium(build_checkerboard(spec, comm).membrane)
    medium.restore(State(**expected(medium)))
    arrays = medium_arrays(medium)
    assert sorted(arrays) == ["medium.extra", "medium.stage", "medium.strain", "medium.stress"]
    write_checkpoint(
        shared_tmp,
        1,
        comm,
        keys={"qp": qp_keys(medium)},
        arrays={k: ("qp", v) for k, v in arrays.items()},
        meta={},
    )
    ck = shared_tmp / "step-000001"
    for c in (comm, MPI.COMM_SELF):
        if c is MPI.COMM_SELF and comm.rank != 0:
            continue
        fresh = Medium(build_checkerboard(spec, c).membrane)
        got, same = read_arrays(ck, read_meta(ck, c), c, {"qp": qp_keys(fresh)})
        assert same == (c.size == comm.size)
        restore_medium(fresh, got)
        state = fresh.snapshot()
        for name, want in expected(fresh).items():  # owned and ghost points
            np.testing.assert_array_equal(getattr(state, name), want, err_msg=name)
    comm.barrier()


def test_a_key_the_checkpointed_run_did_not_have_counts_as_its_default():
    """A checkpoint written before ``loading.stop_at_opening`` existed restarts with its
    default, not with another."""
    saved = {"case": case_to_dict(load_case("drape"))}
    del saved["case"]["loading"]["stop_at_opening"]
    check_same_case(saved, case_to_dict(load_case("drape")))
    with pytest.raises(InputError) as info:
        change = "loading.stop_at_opening=false"
        check_same_case(saved, case_to_dict(load_case("drape", overrides=[change])))
    assert info.value.field == "loading.stop_at_opening"


def test_a_checkpoint_from_before_impose_symmetry_ran_free():
    """``solver.impose_symmetry`` came in false, and defaults to true on a square implicit
    blank since session 17: a checkpoint without the key ran free, so it restarts with
    ``solver.impose_symmetry=false`` and is refused with the new default, naming the
    field. A checkpoint with the key false (written by the old default) is refused the
    same way."""
    free = ["solver.impose_symmetry=false"]
    assert load_case("drape").solver.impose_symmetry  # the new default
    saved = {"case": case_to_dict(load_case("drape", overrides=free))}
    check_same_case(saved, case_to_dict(load_case("drape", overrides=free)))
    del saved["case"]["solver"]["impose_symmetry"]
    check_same_case(saved, case_to_dict(load_case("drape", overrides=free)))
    for case in ({"case": case_to_dict(load_case("drape", overrides=free))}, saved):
        with pytest.raises(InputError) as info:
            check_same_case(case, case_to_dict(load_case("drape")))
        assert info.value.field == "solver.impose_symmetry"
    # the explicit drape never imposed it: its default is false, old and new
    explicit = ["solver.method=explicit"]
    saved = {"case": case_to_dict(load_case("drape", overrides=explicit))}
    del saved["case"]["solver"]["impose_symmetry"]
    check_same_case(saved, case_to_dict(load_case("drape", overrides=explicit)))


def test_a_key_whose_default_changed_the_run_counts_as_what_the_run_did():
    """``tools.friction_law`` and ``solver.symmetry_method`` came in with new defaults
    ("stick_slip", "eliminate") that change the run where the friction is on or the
    symmetry imposed. A checkpoint written before them ran with the slip-rate law and the
    penalty tie: it goes on with those and is refused with the new defaults, naming the
    field; where they make no difference (frictionless, symmetry free) the defaults
    pass."""
    sets = ["tools.friction=0.3", "solver.impose_symmetry=true"]
    saved = {"case": case_to_dict(load_case("drape", overrides=sets))}
    del saved["case"]["tools"]["friction_law"]
    del saved["case"]["solver"]["symmetry_method"]
    old = ["tools.friction_law=slip_rate", "solver.symmetry_method=penalty"]
    check_same_case(saved, case_to_dict(load_case("drape", overrides=[*sets, *old])))
    for keep, field in [(old[1], "tools.friction_law"), (old[0], "solver.symmetry_method")]:
        with pytest.raises(InputError) as info:
            check_same_case(saved, case_to_dict(load_case("drape", overrides=[*sets, keep])))
        assert info.value.field == field
    free = ["solver.impose_symmetry=false"]
    plain = {"case": case_to_dict(load_case("drape", overrides=free))}
    del plain["case"]["tools"]["friction_law"]
    del plain["case"]["solver"]["symmetry_method"]
    check_same_case(plain, case_to_dict(load_case("drape", overrides=free)))
