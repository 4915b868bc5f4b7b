"""The run directory: history.csv, summary.json, and the rules that keep them honest.

* a run never writes into another run's directory unless asked to (``--restart``);
* a run that fails on bad input before its first step leaves no directory behind;
* every row of ``history.csv`` is on disk (``fsync``) when :meth:`HistoryWriter.append`
  returns, written with one ``write`` call, so a ``kill -9`` at any moment leaves either the
  whole row or none of it; floats are written with ``repr`` and read back bit for bit;
* ``summary.json`` is replaced atomically (temporary file, ``fsync``, ``os.replace``): a
  reader sees the old file or the new one, never half of one.

Under MPI only rank 0 touches the file system. Every function here takes the communicator
and is collective: rank 0 does the work and broadcasts the outcome, so that every rank
returns the same value or raises the same exception (no rank is left waiting in a later
collective call). ``comm=None`` means a serial run without MPI.

Units: whatever the columns hold; by the project's convention inch, lbf, s, psi, degrees.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import pickle
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from .exceptions import InputError, PreformError

__all__ = [
    "HISTORY_FILE",
    "RUN_MARKERS",
    "SUMMARY_FILE",
    "HistoryWriter",
    "RunDirectory",
    "discard_if_empty",
    "json_ready",
    "prepare_run_directory",
    "read_history",
    "save_figure",
    "write_atomic",
    "write_bytes_atomic",
    "write_json_atomic",
]

logger = logging.getLogger(__name__)

HISTORY_FILE = "history.csv"
SUMMARY_FILE = "summary.json"
#: Files whose presence means a directory holds a run.
RUN_MARKERS = (SUMMARY_FILE, HISTORY_FILE)

# --- rank 0 does, everyone learns -------------------------------------------------------


def _rank(comm) -> int:
    return 0 if comm is None else comm.rank


def _shareable(exc: BaseException) -> BaseException:
    """``exc`` if it pickles (to be broadcast), else a PreformError with its text."""
    try:
        pickle.dumps(exc)
        return exc
    except Exception:
        return PreformError(f"{type(exc).__name__}: {exc}")


def _on_rank0[T](comm, work: Callable[[], T]) -> T:
    """Run ``work`` on rank 0; every rank returns its result or raises its exception."""
    result: Any = None
    error: BaseException | None = None
    if _rank(comm) == 0:
        try:
            result = work()
        except Exception as e:
            error = e
    if comm is not None and comm.size > 1:
        shared = (result, None if error is None else _shareable(error))
        result, shared_error = comm.bcast(shared if comm.rank == 0 else None, root=0)
        if comm.rank != 0:
            error = shared_error
    if error is not None:
        raise error
    return result


def _fsync_dir(path: Path) -> None:
    """Make a directory entry (a new or renamed file) durable; best effort."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# --- the run directory ------------------------------------------------------------------


class RunDirectory(Path):
    """A run directory's path that remembers whether :func:`prepare_run_directory` made it.

    ``created`` is True when this call created the directory; pass it to
    :func:`discard_if_empty`. Paths derived from it (``run / "history.csv"``) are plain
    :class:`~pathlib.Path` objects.
    """

    def __init__(self, *args: Any, created: bool = False):
        super().__init__(*args)
        self.created = created

    def with_segments(self, *pathsegments: Any) -> Path:
        return Path(*pathsegments)

    def __reduce__(self):
        return (RunDirectory, (str(self),), {"created": self.created})

    def __setstate__(self, state: dict) -> None:
        self.created = state["created"]


def _markers(path: Path) -> list[str]:
    return [m for m in RUN_MARKERS if (path / m).exists()]


def prepare_run_directory(
    path: str | os.PathLike, comm, *, restart: bool = False, field: str = "out"
) -> RunDirectory:
    """Create the run directory ``path`` (parents too) and return it, on every rank.

    A directory that already holds a run (``summary.json`` or ``history.csv``) is refused
    unless ``restart``; so is anything at ``path`` that is not a directory, or a directory
    that cannot be created. The refusal is one :class:`InputError` (``field``, default
    ``"out"``, the command line's option) raised on every rank. The result's ``created``
    tells whether this call made the directory (see :func:`discard_if_empty`); parents it
    made on the way are not recorded. With ``restart`` a missing directory is created like
    a new one (the solver decides whether there is anything to restart from). Collective.
    """
    p = Path(path)

    def work() -> bool:
        if p.exists() and not p.is_dir():
            raise InputError(field, f"{p} is not a directory: must be a new or empty directory")
        if p.is_dir():
            found = _markers(p)
            if found and not restart:
                raise InputError(
                    field,
                    f"{p} holds another run ({', '.join(found)}): must be a new or empty "
                    "directory, or use --restart",
                )
            return False
        try:
            p.mkdir(parents=True)
        except FileExistsError:  # created meanwhile by someone else: not ours
            if not p.is_dir():
                raise InputError(
                    field, f"{p} is not a directory: must be a new or empty directory"
                ) from None
            return False
        except OSError as e:
            raise InputError(
                field, f"{p}: cannot create it ({e.strerror or e}): must be a writable directory"
            ) from None
        _fsync_dir(p.parent)
        return True

    created = _on_rank0(comm, work)
    return RunDirectory(p, created=created)


def _holds_result(path: Path) -> bool:
    """Whether anything under ``path`` looks like a result.

    Not a result: empty files, empty directories, a history.csv with its header only.
    """
    for root, _dirs, files in os.walk(path):
        for name in files:
            f = Path(root) / name
            try:
                size = f.stat().st_size
            except OSError:  # a dangling link, a file removed meanwhile: keep, to be safe
                return True
            if size == 0:
                continue
            if name == HISTORY_FILE and Path(root) == path and not _data_lines(f):
                continue
            return True
    return False


def _data_lines(history: Path) -> int:
    with open(history, newline="") as fh:
        lines = [line for line in fh if line.strip()]
    return max(0, len(lines) - 1)


def discard_if_empty(path: str | os.PathLike, created: bool, comm) -> bool:
    """Remove the run directory if this run created it and it holds no result.

    For a run that fails (e.g. on bad input) before its first step. A directory we did not
    create, or one with a result in it (any non-empty file other than a header-only
    ``history.csv``), is left alone. Returns whether it was removed, on every rank.
    Collective.
    """
    p = Path(path)

    def work() -> bool:
        if not created or not p.is_dir() or _holds_result(p):
            return False
        shutil.rmtree(p)
        _fsync_dir(p.parent)
        return True

    return _on_rank0(comm, work)


# --- history.csv ------------------------------------------------------------------------


def _cell(column: str, value: object) -> str:
    """One CSV field: floats by repr (exact round trip), ints as ints, strings as given."""
    if isinstance(value, bool | np.bool_):
        return str(int(value))
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if isinstance(value, str):
        return value
    raise ValueError(
        f"history column {column!r}: {value!r} ({type(value).__name__}) must be a float, an "
        "int or a str"
    )


def _csv_line(cells: Sequence[str]) -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(cells)
    return buf.getvalue().encode("utf-8")


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


class HistoryWriter:
    """Append-only ``history.csv``: one fsync'ed row per converged step.

    ``path`` is the CSV file, ``columns`` its header in order. Use as a context manager
    (``with HistoryWriter(run / "history.csv", columns, comm) as h: h.append(row)``).
    Opening writes the header once; if the file exists already (a restart) the header must
    equal ``columns`` (else :class:`InputError`) and rows are appended after it. A last line
    cut short by a crash (no final newline) is dropped on opening, with a warning.

    Opening and :meth:`append` are collective (rank 0 writes, every rank raises the same
    error); every rank must pass the same rows.
    """

    def __init__(self, path: str | os.PathLike, columns: Sequence[str], comm):
        cols = [str(c) for c in columns]
        if not cols or any(not c for c in cols) or len(set(cols)) != len(cols):
            raise ValueError(f"history columns {cols!r} must be non-empty and unique")
        self.path = Path(path)
        self.columns: tuple[str, ...] = tuple(cols)
        self.comm = comm
        self._fd: int | None = None
        self._open = False

    # context manager
    def __enter__(self) -> HistoryWriter:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def open(self) -> None:
        """Open (rank 0), check or write the header. Collective."""
        if self._open:
            return
        opened: list[int] = []  # the descriptor stays on rank 0: it is not broadcast

        def work() -> None:
            opened.append(self._open_rank0())

        _on_rank0(self.comm, work)
        self._fd = opened[0] if opened else None
        self._open = True

    def _open_rank0(self) -> int:
        p = self.path
        existed = p.exists()
        if existed and not p.is_file():
            raise InputError(str(p), "is not a file: must be a history CSV file")
        if existed and p.stat().st_size > 0:
            self._check_existing(p)
        fd = os.open(p, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            if os.fstat(fd).st_size == 0:
                _write_all(fd, _csv_line(self.columns))
                os.fsync(fd)
            if not existed:
                _fsync_dir(p.parent)
        except BaseException:
            os.close(fd)
            raise
        return fd

    def _check_existing(self, p: Path) -> None:
        raw = p.read_bytes()
        if not raw.endswith(b"\n"):
            cut = raw.rfind(b"\n") + 1
            logger.warning(
                "%s: dropping a last line cut short by a crash (%d bytes)", p, len(raw) - cut
            )
            os.truncate(p, cut)
            raw = raw[:cut]
        if not raw:
            return
        header = next(csv.reader(io.StringIO(raw.decode("utf-8", errors="replace"))), [])
        if tuple(header) != self.columns:
            raise InputError(
                str(p),
                f"header {','.join(header)} does not match the columns "
                f"{','.join(self.columns)}: must be the history of the same kind of run",
            )

    def append(self, row: Mapping[str, float | int | str]) -> None:
        """Write one row (a value for every column, nothing else) and fsync it. Collective.

        Floats are written by ``repr`` (``nan``, ``inf`` included), ints and booleans as
        integers, strings as given (quoted by the csv rules where needed).
        """
        if not self._open:
            raise ValueError(f"{self.path}: the history writer is not open")
        missing = [c for c in self.columns if c not in row]
        extra = [k for k in row if k not in self.columns]
        if missing or extra:
            raise ValueError(f"history row: missing columns {missing}, unknown columns {extra}")
        line = _csv_line([_cell(c, row[c]) for c in self.columns])

        def work() -> None:
            if self._fd is None:  # rank 0 holds the descriptor once open
                raise PreformError(f"{self.path}: the history file is not open on rank 0")
            _write_all(self._fd, line)  # one write: a whole row or none of it
            os.fsync(self._fd)

        _on_rank0(self.comm, work)

    def flush(self) -> None:
        """Rows are on disk when :meth:`append` returns; nothing is buffered."""

    def close(self) -> None:
        """Close the file (not collective)."""
        if self._fd is not None:
            os.close(self._fd)
        self._fd = None
        self._open = False


def read_history(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """``history.csv`` as column -> array, in header order.

    Columns whose every value is a number are float arrays (ints included; ``nan`` and
    ``inf`` read back as such); the others are arrays of str. A last line cut short by a
    crash is ignored. Local: every rank that calls it reads the file.
    """
    p = Path(path)
    raw = p.read_bytes()
    if raw and not raw.endswith(b"\n"):
        raw = raw[: raw.rfind(b"\n") + 1]
    rows = list(csv.reader(io.StringIO(raw.decode("utf-8"))))
    rows = [r for r in rows if r]
    if not rows:
        raise ValueError(f"{p}: no header: not a history file")
    header, data = rows[0], rows[1:]
    for n, r in enumerate(data, start=2):
        if len(r) != len(header):
            raise ValueError(f"{p}: line {n} has {len(r)} fields, the header {len(header)}")
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        values = [r[j] for r in data]
        try:
            out[name] = np.array([float(v) for v in values], dtype=float)
        except ValueError:
            out[name] = np.array(values, dtype=str)
    return out


# --- summary.json -----------------------------------------------------------------------


def json_ready(data: Any) -> Any:
    """``data`` with NaN/inf as None, numpy scalars and arrays as Python, paths as str."""
    if isinstance(data, Mapping):
        return {str(k): json_ready(v) for k, v in data.items()}
    if isinstance(data, np.ndarray):
        return json_ready(data.tolist())
    if isinstance(data, list | tuple):
        return [json_ready(v) for v in data]
    if isinstance(data, bool | np.bool_):
        return bool(data)
    if isinstance(data, np.integer):
        return int(data)
    if isinstance(data, float | np.floating):
        x = float(data)
        return x if math.isfinite(x) else None
    if isinstance(data, os.PathLike):
        return os.fspath(data)
    return data


def write_json_atomic(path: str | os.PathLike, data: Any, comm) -> None:
    """Write ``data`` as JSON to ``path`` atomically (rank 0). Collective.

    A temporary file in the same directory is written, fsync'ed and renamed over ``path``
    (``os.replace``); on failure it is removed and ``path`` is untouched. NaN and inf
    become ``null``; anything else JSON cannot hold raises TypeError on every rank.
    """
    p = Path(path)

    def work() -> None:
        text = json.dumps(json_ready(data), indent=2, allow_nan=False) + "\n"
        write_bytes_atomic(p, text.encode("utf-8"))

    _on_rank0(comm, work)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (:func:`write_atomic`)."""
    write_atomic(path, lambda fh: fh.write(data))


def write_atomic(path: str | os.PathLike, write: Callable[[Any], object]) -> None:
    """Write ``path`` whole or not at all (this process only): ``write(fh)`` fills a
    temporary binary file beside it, which is fsync'ed and renamed over it, and the
    directory is fsync'ed; readable by all (mode 0644: mkstemp's own is 0600). The
    temporary file is removed on any error."""
    p = Path(path)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o644)
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(p.parent)


def save_figure(fig, path: str | os.PathLike, **savefig_options) -> Path:
    """A matplotlib figure as a PNG at ``path`` (its directory made if need be), whole or
    not at all (:func:`write_atomic`); ``savefig_options`` go to ``fig.savefig`` (dpi,
    bbox_inches, ...). Mode 0644 whatever the umask, like every result file. The figure
    stays open. Returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(p, lambda fh: fig.savefig(fh, format="png", **savefig_options))
    return p
