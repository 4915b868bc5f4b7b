"""``preform run CASE --out DIR --restart``: go on from the newest checkpoint of DIR.

Before anything is written, :func:`check_restart` finds the checkpoint and compares its
case with the one being run (a missing checkpoint or a different case is one
:class:`~dolfinx_preform.exceptions.InputError`: exit code 2, nothing touched). Once the
case is built, :func:`resume_run` puts the checkpointed state back
(:func:`dolfinx_preform.checkpoint.restore`), rewrites ``history.csv`` atomically with the
checkpoint's rows (a killed run may have written rows past its last checkpoint: they are
computed again, identically) and removes the stopped run's ``summary.json`` (the restarted
run writes its own at the end). Fields of the restarted run go to
``DIR/fields/restart-stepNNNNNN/`` so that the first run's files are kept. Units: those
of the run (inch, lbf, s, psi; elongation as a fraction of L).
"""

from __future__ import annotations

import math
from pathlib import Path

from ..checkpoint import LoopState, check_same_case, find_checkpoint, read_meta, restore
from ..config import case_to_dict
from ..results import (
    HISTORY_FILE,
    SUMMARY_FILE,
    _cell,
    _csv_line,
    _fsync_dir,
    _on_rank0,
    write_bytes_atomic,
)

__all__ = ["check_restart", "reset_history", "resume_run"]


def check_restart(out, case, comm) -> tuple[Path, dict]:
    """(checkpoint directory, its meta data) for restarting ``case`` in ``out``. Collective."""
    checkpoint = find_checkpoint(out, comm)
    meta = read_meta(checkpoint, comm)
    check_same_case(meta, case_to_dict(case))
    return checkpoint, meta


def _rewrite_history(path: Path, columns, rows) -> None:
    lines = [_csv_line(list(columns))]
    for r in rows:
        vals = {c: (math.nan if r.get(c) is None else r[c]) for c in columns}
        lines.append(_csv_line([_cell(c, vals[c]) for c in columns]))
    write_bytes_atomic(path, b"".join(lines))


def reset_history(run_dir, columns, rows: list[dict], comm, extra: dict | None = None) -> None:
    """Rewrite ``history.csv`` with the checkpoint's ``rows`` (json null back to nan, in
    place) and remove the stopped run's ``summary.json``; ``extra``: other CSV files of
    the run (file name -> (columns, rows)) rewritten the same way. Collective."""
    for r in rows:  # json null (a non-finite value) back to nan
        for k, v in r.items():
            if v is None:
                r[k] = math.nan
    rd = Path(run_dir)

    def work() -> None:
        _rewrite_history(rd / HISTORY_FILE, columns, rows)
        for name, (cols, extra_rows) in (extra or {}).items():
            _rewrite_history(rd / name, cols, extra_rows)
        (rd / SUMMARY_FILE).unlink(missing_ok=True)
        _fsync_dir(rd)

    _on_rank0(comm, work)


def resume_run(run, run_dir, resume_from: tuple[Path, dict], columns) -> LoopState:
    """Restore the checkpoint into ``run``; reset history.csv to its rows. Collective."""
    checkpoint, meta = resume_from
    sys_ = run.system
    u_n, u_nm1 = sys_.create_vector(), sys_.create_vector()
    state = restore(run, checkpoint, meta, u_n, u_nm1)
    reset_history(run_dir, columns, state.history, run.comm)
    return state
