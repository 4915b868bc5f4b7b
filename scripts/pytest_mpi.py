"""Run pytest on every MPI rank; rank 0 reports, the exit code is the worst rank's.

Usage: mpiexec -n 2 .venv/bin/python scripts/pytest_mpi.py [pytest args]

Ranks other than 0 write their pytest output to ``pytest-rank<N>.log`` in the system
temporary directory, printed by rank 0's process if that rank failed.
"""

import contextlib
import os
import sys
import tempfile

with contextlib.suppress(ImportError):  # the PyPI wheel: MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401  (Debian's DOLFINx has no such module)
import pytest
from mpi4py import MPI


def main() -> int:
    comm = MPI.COMM_WORLD
    log = None
    if comm.rank > 0:
        log = os.path.join(tempfile.gettempdir(), f"pytest-rank{comm.rank}.log")
        fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(fd, 1)
        os.dup2(fd, 2)
    # one pytest temporary root per rank: the ranks would race cleaning a shared one
    base = os.path.join(tempfile.gettempdir(), f"pytest-mpi-rank{comm.rank}")
    rc = int(pytest.main([*sys.argv[1:], f"--basetemp={base}"]))
    sys.stdout.flush()  # a rank's log whole before rank 0 prints it
    sys.stderr.flush()
    codes = comm.gather(rc, root=0)
    logs = comm.gather(log, root=0)
    if comm.rank == 0:
        for r, (code, path) in enumerate(zip(codes, logs, strict=True)):
            if r > 0 and code != 0:
                print(f"--- rank {r} exited {code}; its log ({path}):", flush=True)
                with open(path) as f:
                    print(f.read()[-20000:], flush=True)
        if any(codes):
            print(f"mpi ranks: {comm.size}, exit codes {codes}", flush=True)
    return comm.allreduce(rc, op=MPI.MAX)


if __name__ == "__main__":
    sys.exit(main())
