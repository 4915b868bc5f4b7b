"""What the restart tests share: a run stopped on a condition (standing for a run killed
after a converged step or a history row), the one-line bad-input check of the command
line, and a directory's files (to show a refused restart touched none)."""

from dolfinx_preform.cli import main


class Stop(Exception):
    """Stands for a run killed after a converged step or a history row."""


def stop_when(test):
    """An ``on_step`` callback raising :class:`Stop` after the first row with ``test(row)``."""

    def on_step(row, milestone, newton):
        if test(row):
            raise Stop

    return on_step


def stop_after_rows(k):
    """An ``on_step`` callback raising :class:`Stop` after the k-th row."""
    rows = []

    def test(row):
        rows.append(row)
        return len(rows) == k

    return stop_when(test)


def one_line_exit_2(argv, capsys, comm, field):
    """``preform ARGV`` exits 2 with one line on stderr, naming ``field`` (rank 0 checks
    it and returns it; other ranks return "")."""
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    if comm.rank == 0:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(f"preform: error: {field}: "), lines[0]
        return lines[0]
    return ""


def files(path):
    """Name -> bytes of the files directly in ``path``."""
    return {p.name: p.read_bytes() for p in path.iterdir() if p.is_file()}
