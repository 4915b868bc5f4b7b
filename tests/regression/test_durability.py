"""A run killed with ``kill -9`` keeps every converged step it wrote, and no torn row."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from dolfinx_preform.cli import main
from dolfinx_preform.results import read_history

from ..conftest import serial_only

ARGS = ["--set", "mesh.cell=1/3", "--set", "loading.max_elongation=0.3", "--quiet"]


@serial_only()
def test_kill_9_mid_run_loses_no_converged_step(tmp_path, capsys):
    exe = Path(sys.executable).with_name("preform")
    out = tmp_path / "killed"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "HYDRA_"))}
    child = subprocess.Popen(
        [str(exe), "run", "bias-extension", "--out", str(out), *ARGS],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    history = out / "history.csv"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and child.poll() is None:
            if history.exists() and history.read_bytes().count(b"\n") >= 6:  # header + 5
                break
            time.sleep(0.02)
        assert child.poll() is None, "the run ended before it could be killed"
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert child.returncode == -signal.SIGKILL
    raw = history.read_bytes()
    assert raw.endswith(b"\n")  # whole rows only
    killed = read_history(history)
    assert not (out / "summary.json").exists()  # the run did not claim to be finished
    # the same run uninterrupted: the killed run's rows are its first rows, bit for bit
    assert main(["run", "bias-extension", "--out", str(tmp_path / "full"), *ARGS]) in (0, 1)
    capsys.readouterr()
    full = read_history(tmp_path / "full" / "history.csv")
    n = len(killed["step"])
    assert n >= 5
    for col in ("step", "elongation", "force", "center_half_angle", "min_jacobian"):
        np.testing.assert_array_equal(killed[col], full[col][:n], err_msg=col)


@serial_only()
def test_kill_9_then_restart_gives_the_uninterrupted_history(tmp_path, capsys):
    """``preform run --restart`` after a ``kill -9``: the same history as a run left alone
    (rows past the last checkpoint are computed again; serial: bit for bit)."""
    exe = Path(sys.executable).with_name("preform")
    args = [*ARGS, "--set", "output.checkpoint_every=2", "--set", "output.plots=false"]
    out = tmp_path / "killed"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "HYDRA_"))}
    cmd = [str(exe), "run", "bias-extension", "--out", str(out), *args]
    child = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    history = out / "history.csv"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and child.poll() is None:
            if history.exists() and history.read_bytes().count(b"\n") >= 6:  # header + 5
                break
            time.sleep(0.02)
        assert child.poll() is None, "the run ended before it could be killed"
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert (out / "checkpoints").is_dir()
    r = subprocess.run([*cmd, "--restart"], env=env, capture_output=True, text=True)
    assert r.returncode in (0, 1), r.stderr  # the thesis model stops at its limit (exit 1)
    assert "Traceback" not in r.stderr
    assert main(["run", "bias-extension", "--out", str(tmp_path / "full"), *args]) == r.returncode
    capsys.readouterr()
    full = read_history(tmp_path / "full" / "history.csv")
    restarted = read_history(history)
    assert len(restarted["step"]) == len(full["step"])
    for col in full:
        if col != "wall_time":
            np.testing.assert_array_equal(restarted[col], full[col], err_msg=col)
