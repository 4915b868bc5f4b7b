#!/usr/bin/env bash
# Set up dolfinx_preform from a clean clone, then optionally run the main job or the tests.
#
#   bash scripts/setup.sh          set up only (idempotent: does nothing when up to date)
#   bash scripts/setup.sh run      set up, then run the main job (see README)
#   bash scripts/setup.sh test     set up, then run the tests serially and under mpiexec -n 2
#
# What "set up" does:
#   1. finds a Python >= 3.12 (PREFORM_PYTHON, python3.13, python3.12, python3, then
#      pyenv's versions/3.1x.*), and fails with a clear message when there is none;
#   2. checks the EGL libraries pyvista needs for offscreen rendering and installs them
#      with apt-get when they are missing and this is Debian run as root (else fails);
#   3. creates .venv/ in the repository root with that Python and installs the package
#      with its test extras from the registries (pip install -e ".[test]"); it reinstalls
#      only when pyproject.toml changed since the last install.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$VENV/.preform-installed"
APT_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1)

say() { printf 'setup: %s\n' "$*" >&2; }
die() { printf 'setup: error: %s\n' "$*" >&2; exit 1; }

python_ok() {  # a runnable interpreter of version >= 3.12
  "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1
}

find_python() {
  local c candidates=()
  [ -n "${PREFORM_PYTHON:-}" ] && candidates+=("$PREFORM_PYTHON")
  candidates+=(python3.13 python3.12 python3)
  if command -v pyenv >/dev/null 2>&1; then
    local root
    root="$(pyenv root 2>/dev/null || true)"
    if [ -n "$root" ]; then
      # newest first
      for c in $(ls -d "$root"/versions/3.1[2-9]* 2>/dev/null | sort -rV); do
        candidates+=("$c/bin/python")
      done
    fi
  fi
  for c in /usr/bin/python3.13 /usr/bin/python3.12; do candidates+=("$c"); done
  for c in "${candidates[@]}"; do
    if command -v "$c" >/dev/null 2>&1 && python_ok "$c"; then
      command -v "$c"
      return 0
    fi
  done
  return 1
}

have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }

egl_ok() { have_lib 'libEGL.so.1' && have_lib 'libEGL_mesa.so.0' && have_lib 'libgbm.so.1' \
  && ls /usr/lib/*/dri/*_dri.so /usr/lib/*/dri/*.so >/dev/null 2>&1; }

ensure_egl() {
  egl_ok && return 0
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    say "installing the EGL libraries for offscreen rendering: ${APT_PACKAGES[*]}"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      "${APT_PACKAGES[@]}" >/dev/null
    egl_ok || die "EGL libraries still missing after apt-get install ${APT_PACKAGES[*]}"
  else
    die "EGL libraries for offscreen rendering are missing (need: ${APT_PACKAGES[*]}); \
install them as root: apt-get install ${APT_PACKAGES[*]}"
  fi
}

ensure_venv() {
  local py stamp_want
  stamp_want="$(sha256sum "$ROOT/pyproject.toml" | cut -d' ' -f1)"
  if [ -x "$VENV/bin/python" ] && python_ok "$VENV/bin/python" && [ -f "$STAMP" ] \
      && [ "$(cat "$STAMP")" = "$stamp_want" ] && [ -x "$VENV/bin/preform" ]; then
    return 0
  fi
  py="$(find_python)" || die "no Python >= 3.12 found (tried PREFORM_PYTHON, python3.13, \
python3.12, python3 and pyenv's versions); install one or set PREFORM_PYTHON=/path/to/python3.12"
  if [ ! -x "$VENV/bin/python" ] || ! python_ok "$VENV/bin/python"; then
    say "creating $VENV with $py ($("$py" -c 'import sys; print(sys.version.split()[0])'))"
    rm -rf "$VENV"
    if ! "$py" -m venv "$VENV" 2>/dev/null; then
      # Debian splits venv off: python3.X-venv
      local ver
      ver="$("$py" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')"
      if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        say "installing python$ver-venv"
        DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "python$ver-venv" >/dev/null
        rm -rf "$VENV"
        "$py" -m venv "$VENV" || die "cannot create a virtual environment with $py"
      else
        die "cannot create a virtual environment with $py (Debian: apt-get install python$ver-venv)"
      fi
    fi
  fi
  say "installing dolfinx_preform and its dependencies into $VENV (a few minutes the first time)"
  local log="$VENV/pip-install.log"
  if ! { "$VENV/bin/python" -m pip install --upgrade pip \
         && "$VENV/bin/python" -m pip install -e "$ROOT[test]"; } >"$log" 2>&1; then
    tail -n 40 "$log" >&2
    die "pip install -e '.[test]' failed (last lines above; whole log: $log)"
  fi
  printf '%s\n' "$stamp_want" > "$STAMP"
}

run_main() {
  # The main job: the thesis' bias-extension test (16 x 8 in, 4608 shells + 4608 trusses)
  # to its requested 25 % elongation, or to the discrete model's kinematic limit.
  local out="$ROOT/results/bias_extension" rc=0
  if [ -e "$out/summary.json" ] || [ -e "$out/history.csv" ]; then
    out="$out-$(date +%Y%m%d-%H%M%S)"
  fi
  "$VENV/bin/preform" run bias-extension --out "$out" "$@" || rc=$?
  case "$rc" in
    0) say "completed; results in $out (history.csv, summary.json, *.png, fields/)" ;;
    1) say "stopped early (see status in $out/summary.json); results so far in $out" ;;
    *) exit "$rc" ;;
  esac
}

run_tests() {
  cd "$ROOT"
  local rc=0
  # The suite runs in batches, each in its own process (serially) or mpiexec (np=2):
  # DOLFINx objects hold MPI communicators until they are collected, and one process
  # running the whole suite exhausts MPICH's 2048 context ids ("Too many communicators":
  # measured under mpiexec -n 2, and serially too once the suite passed ~700 tests).
  local batch
  # (tests/regression in three parts: at np=2 the single batch ended with exit 157 four
  # files in, and tests/regression/test_[a-e]*.py failed one run in three with "PETSc
  # error 101" in test_explicit_drape's first solve, each file passing on its own; and
  # test_[f-z]*.py at np=2 ended with exit 15 in test_unit_cell_study once the explicit
  # drape's restart tests had a friction variant, each part passing on its own)
  local -a groups=("tests/regression/test_[a-d]*.py" "tests/regression/test_e*.py"
    "tests/regression/test_[f-r]*.py" "tests/regression/test_[s-z]*.py"
    "tests/unit/test_[ab]*.py" "tests/unit/test_c*.py"
    "tests/unit/test_[d-m]*.py" "tests/unit/test_[n-r]*.py" "tests/unit/test_[s-z]*.py")
  if [ $# -gt 0 ]; then  # the caller's own selection: one run each way
    say "tests, serial"
    "$VENV/bin/python" -m pytest -m "not slow" "$@" || rc=$?
    [ "$rc" = 0 ] || { say "serial tests failed (exit $rc)"; exit "$rc"; }
    say "tests, mpiexec -n 2"
    timeout 1800 "$VENV/bin/mpiexec" -n 2 "$VENV/bin/python" "$ROOT/scripts/pytest_mpi.py" \
      -m "not slow" "$@" || rc=$?
    [ "$rc" = 0 ] || { say "parallel tests failed (exit $rc)"; exit "$rc"; }
    return 0
  fi
  for batch in "${groups[@]}"; do
    say "tests, serial: $batch"
    # shellcheck disable=SC2086  # the glob expands here, to a list of test files
    "$VENV/bin/python" -m pytest -q -m "not slow" $batch || rc=$?
    [ "$rc" = 0 ] || { say "serial tests failed (exit $rc)"; exit "$rc"; }
  done
  for batch in "${groups[@]}"; do
    say "tests, mpiexec -n 2: $batch"
    # shellcheck disable=SC2086  # the glob expands here, to a list of test files
    timeout 1800 "$VENV/bin/mpiexec" -n 2 "$VENV/bin/python" "$ROOT/scripts/pytest_mpi.py" \
      -m "not slow" $batch || rc=$?
    [ "$rc" = 0 ] || { say "parallel tests failed (exit $rc)"; exit "$rc"; }
  done
}

main() {
  local what="${1:-setup}"
  [ $# -gt 0 ] && shift
  case "$what" in
    setup|run|test) ;;
    *) die "unknown command '$what': must be one of setup, run, test" ;;
  esac
  ensure_egl
  ensure_venv
  case "$what" in
    run) run_main "$@" ;;
    test) run_tests "$@" ;;
  esac
}

main "$@"
