"""The run directory (dolfinx_preform.results): refusals, history rows, atomic summaries.

Serially and under ``mpiexec -n 2``: paths come from ``shared_tmp``; only rank 0 writes, so
file contents are compared on rank 0; every rank calls the same collective functions in
the same order and takes the same branches.
"""

import json
import math
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mpi4py import MPI

from dolfinx_preform.exceptions import InputError
from dolfinx_preform.results import (
    HistoryWriter,
    RunDirectory,
    discard_if_empty,
    prepare_run_directory,
    read_history,
    write_json_atomic,
)

from ..conftest import REPO, serial_only

COLUMNS = ("step", "elongation", "force", "status")


def everyone(comm, value):
    """The values of all ranks (to check that every rank saw the same thing)."""
    return comm.allgather(value)


def raised_on_every_rank(comm, fn, exc_type=InputError):
    """Call ``fn`` on every rank; return the exception, checking every rank raised it."""
    error = None
    try:
        fn()
    except exc_type as e:
        error = e
    assert everyone(comm, None if error is None else str(error)) == [str(error)] * comm.size
    assert error is not None
    return error


# --- prepare_run_directory ---------------------------------------------------------------


def test_new_directory_is_created_and_recorded(shared_tmp, comm):
    run = prepare_run_directory(shared_tmp / "a" / "b" / "run", comm)
    assert isinstance(run, RunDirectory) and isinstance(run, Path)
    assert run.created is True and run.is_dir()
    assert everyone(comm, run.created) == [True] * comm.size
    assert type(run / "history.csv") is type(Path())
    assert pickle.loads(pickle.dumps(run)).created is True


def test_existing_empty_directory_is_used_but_not_ours(shared_tmp, comm):
    run = prepare_run_directory(shared_tmp, comm)
    assert run.created is False
    assert everyone(comm, run.created) == [False] * comm.size


@pytest.mark.parametrize("marker", ["summary.json", "history.csv"])
def test_second_run_into_a_used_directory_is_refused_on_every_rank(shared_tmp, comm, marker):
    run = prepare_run_directory(shared_tmp / "run", comm)
    if marker == "summary.json":
        write_json_atomic(run / marker, {"done": True}, comm)
    else:
        with HistoryWriter(run / marker, COLUMNS, comm) as h:
            h.append({"step": 1, "elongation": 0.005, "force": 0.1, "status": "ok"})
    e = raised_on_every_rank(comm, lambda: prepare_run_directory(run, comm))
    assert e.field == "out"
    assert str(e) == (
        f"out: {run} holds another run ({marker}): must be a new or empty directory, "
        "or use --restart"
    )
    again = prepare_run_directory(run, comm, restart=True)
    assert again.created is False and everyone(comm, again.created) == [False] * comm.size


def test_a_file_where_the_directory_should_be_is_refused(shared_tmp, comm):
    target = shared_tmp / "not_a_dir"
    if comm.rank == 0:
        target.write_text("x")
    comm.barrier()
    e = raised_on_every_rank(comm, lambda: prepare_run_directory(target, comm, restart=True))
    assert e.field == "out" and "is not a directory" in str(e) and "\n" not in str(e)


# --- discard_if_empty ----------------------------------------------------------------------


def test_discard_removes_only_our_directories_without_results(shared_tmp, comm):
    # created by us, empty: removed
    run = prepare_run_directory(shared_tmp / "empty", comm)
    assert everyone(comm, discard_if_empty(run, run.created, comm)) == [True] * comm.size
    assert not run.exists()

    # created by us, only a header (the run failed before its first step): removed
    run = prepare_run_directory(shared_tmp / "header_only", comm)
    with HistoryWriter(run / "history.csv", COLUMNS, comm):
        pass
    (run / "fields").mkdir(exist_ok=True)
    comm.barrier()
    assert discard_if_empty(run, run.created, comm) is True
    assert not run.exists()

    # created by us, with a result: kept
    run = prepare_run_directory(shared_tmp / "with_summary", comm)
    write_json_atomic(run / "summary.json", {"status": "failed"}, comm)
    assert discard_if_empty(run, run.created, comm) is False
    assert (run / "summary.json").is_file()

    run = prepare_run_directory(shared_tmp / "with_row", comm)
    with HistoryWriter(run / "history.csv", COLUMNS, comm) as h:
        h.append({"step": 1, "elongation": 0.005, "force": 0.1, "status": "ok"})
    assert discard_if_empty(run, run.created, comm) is False
    assert run.is_dir()

    run = prepare_run_directory(shared_tmp / "with_mesh", comm)
    if comm.rank == 0:
        (run / "bias.msh").write_text("$MeshFormat")
    comm.barrier()
    assert discard_if_empty(run, run.created, comm) is False

    # not created by us, empty: kept
    if comm.rank == 0:
        (shared_tmp / "theirs").mkdir()
    comm.barrier()
    run = prepare_run_directory(shared_tmp / "theirs", comm)
    assert run.created is False
    assert discard_if_empty(run, run.created, comm) is False
    assert run.is_dir()


# --- history.csv ---------------------------------------------------------------------------


def _row(i):
    return {"step": i, "elongation": 0.005 * i, "force": 1 / (i + 3), "status": f"ok {i}"}


def test_header_once_and_restart_appends(shared_tmp, comm):
    path = shared_tmp / "history.csv"
    with HistoryWriter(path, COLUMNS, comm) as h:
        assert (h._fd is None) == (comm.rank != 0)  # only rank 0 holds a descriptor
        h.append(_row(1))
        h.append(_row(2))
    with HistoryWriter(path, COLUMNS, comm) as h:  # a restart
        h.append(_row(3))
    if comm.rank == 0:
        lines = path.read_text().splitlines()
        assert lines[0] == "step,elongation,force,status"
        assert len(lines) == 4 and lines.count(lines[0]) == 1
        h = read_history(path)
        assert list(h) == list(COLUMNS)
        np.testing.assert_array_equal(h["step"], [1.0, 2.0, 3.0])
        assert h["step"].dtype == float
        assert [float(x) for x in h["force"]] == [1 / 4, 1 / 5, 1 / 6]  # bit for bit
        assert list(h["status"]) == ["ok 1", "ok 2", "ok 3"]


def test_restart_with_other_columns_is_refused_on_every_rank(shared_tmp, comm):
    path = shared_tmp / "history.csv"
    with HistoryWriter(path, COLUMNS, comm) as h:
        h.append(_row(1))

    def reopen():
        with HistoryWriter(path, ("step", "force"), comm):
            pass

    e = raised_on_every_rank(comm, reopen)
    assert e.field == str(path) and "does not match" in str(e) and "\n" not in str(e)


SPECIAL = [
    0.1,
    1 / 3,
    -0.0,
    5e-324,
    2.2250738585072014e-308,
    1.7976931348623157e308,
    math.pi * 1e-17,
    float("nan"),
    float("inf"),
    float("-inf"),
    np.float64(0.1) + np.float64(2e-17),
    np.float32(0.1),
]


def test_rows_round_trip_floats_exactly(shared_tmp, comm):
    path = shared_tmp / "history.csv"
    with HistoryWriter(path, ("i", "x"), comm) as h:
        for i, x in enumerate(SPECIAL):
            h.append({"i": i, "x": x})
    if comm.rank == 0:
        back = read_history(path)["x"]
        want = np.array([float(x) for x in SPECIAL])
        np.testing.assert_array_equal(back, want)  # nan == nan here
        assert np.array_equal(np.signbit(back), np.signbit(want))
        assert back.tobytes() == want.tobytes()


@given(xs=st.lists(st.floats(allow_nan=False, width=64), min_size=1, max_size=20))
def test_rows_round_trip_property(xs):
    with tempfile.TemporaryDirectory() as d:  # this rank's own file: a serial writer
        path = Path(d) / "history.csv"
        with HistoryWriter(path, ("x",), MPI.COMM_SELF) as h:
            for x in xs:
                h.append({"x": x})
        assert read_history(path)["x"].tobytes() == np.array(xs, dtype=float).tobytes()


def test_a_row_is_on_disk_when_append_returns(shared_tmp, comm):
    path = shared_tmp / "history.csv"
    with HistoryWriter(path, COLUMNS, comm) as h:
        h.append(_row(1))
        if comm.rank == 0:
            with open(path) as other:  # another handle, before the writer is closed
                assert other.read().splitlines()[-1] == "1,0.005,0.25,ok 1"
        h.append({"step": 2, "elongation": 0.01, "force": 1e-300, "status": 'a "b", c'})
        if comm.rank == 0:
            assert read_history(path)["status"][-1] == 'a "b", c'
            assert read_history(path)["force"][-1] == 1e-300
        comm.barrier()


def test_bad_rows_are_refused(shared_tmp, comm):
    path = shared_tmp / "history.csv"
    with HistoryWriter(path, COLUMNS, comm) as h:
        row = _row(1)
        with pytest.raises(ValueError, match="missing columns"):
            h.append({k: v for k, v in row.items() if k != "force"})
        with pytest.raises(ValueError, match="unknown columns"):
            h.append({**row, "extra": 1.0})
        with pytest.raises(ValueError, match="must be a float"):
            h.append({**row, "force": [1.0]})
        h.append(row)
    with pytest.raises(ValueError, match="unique"):
        HistoryWriter(path, ("a", "a"), comm)
    if comm.rank == 0:
        assert len(read_history(path)["step"]) == 1


def test_a_torn_last_line_is_dropped(shared_tmp, comm):
    path = shared_tmp / "history.csv"
    if comm.rank == 0:
        path.write_bytes(b"i,x\n0,0.5\n1,0.2")  # a row cut short (no final newline)
    comm.barrier()
    if comm.rank == 0:
        np.testing.assert_array_equal(read_history(path)["x"], [0.5])
    with HistoryWriter(path, ("i", "x"), comm) as h:
        h.append({"i": 1, "x": 0.25})
    if comm.rank == 0:
        assert path.read_bytes() == b"i,x\n0,0.5\n1,0.25\n"


_WRITER = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, sys.argv[2])
    from dolfinx_preform.results import HistoryWriter
    cols = ["step"] + [f"c{j}" for j in range(40)]
    with HistoryWriter(sys.argv[1], cols, None) as h:
        i = 0
        while True:
            h.append({"step": i, **{f"c{j}": (i + 1) / (j + 3) for j in range(40)}})
            i += 1
    """
)


@serial_only()
def test_kill_9_leaves_whole_rows(shared_tmp):
    path = shared_tmp / "history.csv"
    child = subprocess.Popen([sys.executable, "-c", _WRITER, str(path), str(REPO)])
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if path.exists() and path.read_bytes().count(b"\n") > 21:  # header + 21 rows
                break
            time.sleep(0.01)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert child.returncode == -signal.SIGKILL
    raw = path.read_bytes()
    assert raw.endswith(b"\n")  # no torn row
    h = read_history(path)
    n = len(h["step"])
    assert n > 20
    np.testing.assert_array_equal(h["step"], np.arange(n))
    np.testing.assert_array_equal(h["c5"], (np.arange(n) + 1) / 8)


# --- summary.json --------------------------------------------------------------------------


def test_write_json_atomic_leaves_no_temp_file(shared_tmp, comm):
    path = shared_tmp / "summary.json"
    data = {
        "status": "converged",
        "force": np.float64(1.5),
        "nan": float("nan"),
        "levels": np.array([0.1, np.inf]),
        "steps": np.int64(3),
        "dir": shared_tmp,
    }
    write_json_atomic(path, data, comm)
    write_json_atomic(path, {**data, "status": "again"}, comm)  # replaces it
    if comm.rank == 0:
        assert sorted(os.listdir(shared_tmp)) == ["summary.json"]
        back = json.loads(path.read_text())
        assert back == {
            "status": "again",
            "force": 1.5,
            "nan": None,
            "levels": [0.1, None],
            "steps": 3,
            "dir": str(shared_tmp),
        }
        assert oct(path.stat().st_mode & 0o777) == oct(0o644)


def test_write_json_atomic_failure_keeps_the_old_file(shared_tmp, comm):
    path = shared_tmp / "summary.json"
    write_json_atomic(path, {"ok": 1}, comm)
    raised_on_every_rank(comm, lambda: write_json_atomic(path, {"bad": object()}, comm), TypeError)
    if comm.rank == 0:
        assert sorted(os.listdir(shared_tmp)) == ["summary.json"]
        assert json.loads(path.read_text()) == {"ok": 1}
