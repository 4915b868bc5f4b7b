"""Every demo runs (at reduced size) and says what it found."""

import os
import subprocess
import sys

import pytest

from ..conftest import REPO, serial_only

DEMOS = sorted((REPO / "demos").glob("*.py"))


@serial_only()
@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
def test_demo_runs(demo, tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "HYDRA_"))}
    env |= {"PREFORM_DEMO_CELL": "2/3", "PREFORM_DEMO_OUT": str(tmp_path), "MPLBACKEND": "Agg"}
    r = subprocess.run(
        [sys.executable, str(demo)], capture_output=True, text=True, env=env, timeout=600
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "status: " in r.stdout


def test_there_are_demos():
    assert DEMOS, "demos/ is empty"
