#!/usr/bin/env bash
# Install dolfinx_preform on Debian trixie with Debian's own DOLFINx (python3-dolfinx 0.9).
#
#   bash scripts/debian_install.sh [SOURCE_DIR] [VENV_DIR]
#
# Run as root on Debian trixie: the Dockerfile's only install step, and what
# scripts/ci_debian.sh runs inside a debootstrap root. It
#   1. installs the Debian packages below with apt-get (no recommends); it skips apt-get
#      altogether when every one is installed already, so a cached root needs no network;
#   2. creates VENV_DIR (default /opt/preform) with --system-site-packages, so that the
#      Debian packages are what the code imports, and installs the package from
#      SOURCE_DIR (default: this script's repository) into it with pip --no-deps
#      --no-build-isolation: nothing is downloaded from PyPI and the system Python is left
#      alone (no --break-system-packages). `preform` is then VENV_DIR/bin/preform.
# Every Python dependency exists as a Debian package; ruff (lint only) is not installed.
set -euo pipefail

SRC="$(cd "${1:-$(dirname "${BASH_SOURCE[0]}")/..}" && pwd)"
VENV="${2:-/opt/preform}"

PACKAGES=(
  # DOLFINx 0.9 with petsc4py, mpi4py, basix, ufl, ffcx; MPI launcher
  python3-dolfinx mpi-default-bin
  # FFCx compiles the forms at run time (cffi): a C compiler and the Python headers
  gcc libc6-dev python3-dev
  # the package's dependencies
  python3-numpy python3-scipy python3-gmsh python3-meshio python3-pyvista
  python3-matplotlib python3-pydantic
  # tests
  python3-pytest python3-hypothesis
  # Mesa GL/EGL for VTK (Debian's VTK renders through X11 only: pyvista pictures need xvfb)
  libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1
  # installing the package
  python3-venv python3-pip python3-setuptools python3-wheel
)

say() { printf 'debian_install: %s\n' "$*" >&2; }
die() { printf 'debian_install: error: %s\n' "$*" >&2; exit 1; }

[ "$(id -u)" = 0 ] || die "run as root (apt-get install)"
. /etc/os-release
[ "${VERSION_CODENAME:-}" = trixie ] || say "warning: written for Debian trixie, this is ${PRETTY_NAME:-unknown}"

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  say "apt-get install ${#missing[@]} packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${PACKAGES[@]}" >/dev/null
  apt-get clean
else
  say "all ${#PACKAGES[@]} Debian packages installed already"
fi

if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV (system site packages)"
  python3 -m venv --system-site-packages "$VENV"
fi
say "installing dolfinx_preform from $SRC into $VENV"
# a private copy of the sources: pip's build must not write into SRC (it may be read-only)
build="$(mktemp -d)"
trap 'rm -rf "$build"' EXIT
tar -C "$SRC" --exclude=__pycache__ -cf - pyproject.toml README.md dolfinx_preform \
  | tar -C "$build" -xf -
"$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation --no-index \
  --disable-pip-version-check --no-warn-script-location "$build" >/dev/null
"$VENV/bin/python" - <<'EOF'
import dolfinx, petsc4py, mpi4py, sys
import dolfinx_preform.compat as c
print(f"debian_install: DOLFINx {dolfinx.__version__} (compat {c.DOLFINX_VERSION}), "
      f"petsc4py {petsc4py.__version__}, mpi4py {mpi4py.__version__}, "
      f"Python {sys.version.split()[0]}", file=sys.stderr)
EOF
