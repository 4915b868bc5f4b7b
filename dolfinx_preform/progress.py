"""Progress bars (rich) for runs, studies and calibrations.

One :class:`Progress` per command; it draws only when asked to *and* this is MPI rank 0
*and* standard output is a terminal (a pipe, a file or a test's captured output gets
nothing), so it never garbles logs. Disabled, every method is a no-op.

A run's bar advances with the load level (elongation, fraction of L, drawn in %) and
shows the step number and the Newton iterations of the last step.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

__all__ = ["Progress", "progress_wanted"]


def progress_wanted(quiet: bool, comm=None, stream=None) -> bool:
    """Whether to draw: not ``quiet``, rank 0 of ``comm`` (None: serial), and ``stream``
    (default ``sys.stdout``) is a terminal."""
    stream = sys.stdout if stream is None else stream
    rank = 0 if comm is None else comm.rank
    isatty = getattr(stream, "isatty", None)
    return (not quiet) and rank == 0 and bool(isatty and isatty())


class Progress:
    """Context manager around :class:`rich.progress.Progress`, or nothing when disabled.

    ``console`` (a :class:`rich.console.Console`) is for tests; by default rich's own,
    on standard output.
    """

    def __init__(self, enabled: bool, console=None):
        self.enabled = enabled
        self._progress = None
        self._run = None
        if enabled:
            from rich.progress import BarColumn, TextColumn, TimeElapsedColumn
            from rich.progress import Progress as RichProgress

            self._progress = RichProgress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.fields[info]}"),
                TimeElapsedColumn(),
                console=console,
                transient=False,
            )

    def __enter__(self) -> Progress:
        if self._progress is not None:
            self._progress.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._progress.stop()

    def run_task(self, label: str, max_elongation: float) -> Callable:
        """A new bar for one run; returns its ``on_step(row, milestone, newton)`` callback.

        ``max_elongation``: the end of the load (fraction of L; for the drape the punch
        travel in inches, shown as a percentage of it)."""
        if self._progress is None:
            return lambda row, milestone=False, newton=None: None
        progress = self._progress
        if self._run is not None:  # one run bar at a time: the finished one goes
            progress.remove_task(self._run)
        task = progress.add_task(label, total=100.0 * max_elongation, info="starting")
        self._run = task

        def on_step(row, milestone=False, newton=None) -> None:
            if "penetration" in row:  # the drape: punch travel (in) against its end
                info = (
                    f"step {row['step']}  {row['penetration']:.3f} in  "
                    f"Newton {row['newton_iterations']}  punch {row['punch_force']:.4g} lbf"
                )
                progress.update(task, completed=100.0 * row["penetration"], info=info)
                return
            progress.update(
                task,
                completed=100.0 * row["elongation"],
                info=f"step {row['step']}  {100 * row['elongation']:.2f} %  "
                f"Newton {row['newton_iterations']}  force {row['force']:.4g} lbf",
            )

        return on_step

    def counter(self, label: str, total: int | None) -> Callable[[str], None]:
        """A bar counting ``total`` items (study members, model evaluations); returns
        ``advance(info)``."""
        if self._progress is None:
            return lambda info="": None
        progress = self._progress
        task = progress.add_task(label, total=total, info="")

        def advance(info: str = "") -> None:
            progress.update(task, advance=1, info=info)

        return advance
