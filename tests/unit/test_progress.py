"""Progress bars: drawn on a terminal on rank 0 only, silent otherwise."""

import io

from rich.console import Console

from dolfinx_preform.progress import Progress, progress_wanted


class _Stream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self._tty = tty

    def isatty(self):
        return self._tty


class _Comm:
    def __init__(self, rank):
        self.rank = rank


def test_only_rank_0_on_a_terminal_unless_quiet():
    assert progress_wanted(False, None, _Stream(True))
    assert not progress_wanted(True, None, _Stream(True))
    assert not progress_wanted(False, None, _Stream(False))
    assert not progress_wanted(False, _Comm(1), _Stream(True))
    assert progress_wanted(False, _Comm(0), _Stream(True))


def test_bar_shows_step_load_and_newton():
    out = io.StringIO()
    console = Console(file=out, force_terminal=True, width=160)
    with Progress(True, console=console) as bar:
        on_step = bar.run_task("bias-extension", 0.25)
        on_step({"step": 7, "elongation": 0.125, "newton_iterations": 4, "force": 1.5})
        advance = bar.counter("study", 3)
        advance("m000: completed")
    text = out.getvalue()
    assert "step 7" in text and "12.50 %" in text and "Newton 4" in text
    assert "m000: completed" in text


def test_disabled_bar_is_silent(capsys):
    with Progress(False) as bar:
        bar.run_task("x", 0.1)({"step": 1, "elongation": 0.1, "newton_iterations": 1})
        bar.counter("y", 1)("done")
    assert capsys.readouterr().out == ""


def test_every_command_has_help(capsys):
    import pytest

    from dolfinx_preform.cli import main

    for command in ("run", "show-config", "plot", "study", "calibrate"):
        with pytest.raises(SystemExit) as e:
            main([command, "--help"])
        assert e.value.code == 0
        assert f"usage: preform {command}" in capsys.readouterr().out
