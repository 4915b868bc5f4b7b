"""The Debian CI stage (scripts/ci_debian.sh) skips loudly, never silently, when it
cannot get its root; the Dockerfile installs with the script CI runs."""

import os
import shutil
import subprocess

import pytest

from ..conftest import REPO, serial_only

SCRIPT = REPO / "scripts" / "ci_debian.sh"


def _as_nobody(env):
    """Run the stage as an unprivileged user (setpriv when we are root)."""
    cmd = ["bash", str(SCRIPT)]
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv: cannot drop privileges")
        cmd = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=60)


@serial_only()
def test_stage_without_root_says_skipped_and_fails_when_required():
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFORM_DEBIAN")}
    env["PREFORM_DEBIAN_ROOT"] = "/nonexistent/preform-root"  # never created: no root rights
    r = _as_nobody(env)
    assert r.returncode == 0, r.stderr
    assert "SKIPPED: not running as root" in r.stdout
    assert "did NOT run" in r.stdout
    assert not os.path.exists("/nonexistent/preform-root.lock")
    r = _as_nobody({**env, "PREFORM_DEBIAN_REQUIRED": "1"})
    assert r.returncode == 1
    assert "SKIPPED" in r.stdout


def test_dockerfile_installs_with_the_ci_script():
    lines = (REPO / "Dockerfile").read_text().splitlines()
    assert [ln for ln in lines if ln.startswith("FROM ")] == ["FROM debian:trixie"]
    run = [ln for ln in lines if ln.startswith("RUN ")]
    assert run and run[0].startswith("RUN bash /opt/src/scripts/debian_install.sh")
    assert "bash scripts/debian_install.sh" in SCRIPT.read_text()  # the same script in CI
    assert any(ln.startswith("VOLUME /out") for ln in lines)
