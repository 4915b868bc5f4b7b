#!/usr/bin/env bash
# CI stage: the test suite on Debian trixie's DOLFINx 0.9, in a debootstrap root.
#
#   bash scripts/ci_debian.sh              the stage (what .ci/run runs)
#   bash scripts/ci_debian.sh --run CMD    the same root and install, then CMD (a shell
#                                          command run in /opt/src inside the root)
#
# 1. Gets a Debian trixie root: the cached one at PREFORM_DEBIAN_ROOT (default
#    /var/cache/dolfinx_preform/trixie) or, when there is none, a fresh one made with
#    `debootstrap --variant=minbase trixie` (debootstrap is apt-get installed on the host
#    when missing). Delete the directory to rebuild it.
# 2. Copies this repository to /opt/src in the root and runs scripts/debian_install.sh
#    there (the Dockerfile's install step): Debian's python3-dolfinx and the other
#    packages (apt-get is skipped when all are installed), then the package into the
#    venv /opt/preform.
# 3. Runs `pytest -m "not slow"` in the root serially, then under `mpiexec -n 2`
#    (PREFORM_DEBIAN_NP=0: serially only). /proc, /sys, /dev, /dev/pts and tmpfs on
#    /dev/shm and /tmp are mounted into the root in a private mount namespace and
#    unmounted on exit (trap; the namespace also drops them if this is killed).
# 4. Prints a stage summary: timings, disk, DOLFINx version, both pytest summaries.
#
# Exit code: 0 passed or SKIPPED, 1 failed. It skips, saying so in a banner, when it
# cannot get the root: not root, no debootstrap, no network. With
# PREFORM_DEBIAN_REQUIRED=1 a skip is a failure (exit 1).
set -uo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ROOT="${PREFORM_DEBIAN_ROOT:-/var/cache/dolfinx_preform/trixie}"
MIRROR="${PREFORM_DEBIAN_MIRROR:-http://deb.debian.org/debian}"
NP="${PREFORM_DEBIAN_NP:-2}"
OK_STAMP="$ROOT/.preform-debootstrap-ok"
T0=$SECONDS

say() { printf 'ci_debian: %s\n' "$*" >&2; }
banner() {
  printf '\n==================== Debian trixie / DOLFINx 0.9 stage ====================\n'
  printf '%s\n' "$@"
  printf '===========================================================================\n\n'
}
skip() {
  banner "SKIPPED: $*" "The tests did NOT run on Debian's DOLFINx 0.9."
  [ "${PREFORM_DEBIAN_REQUIRED:-0}" = 1 ] && exit 1
  exit 0
}

# --- inside the root (started by in_namespace below) ------------------------------------
if [ "${1:-}" = --in-root ]; then
  set -e
  cd /opt/src
  t=$SECONDS
  bash scripts/debian_install.sh /opt/src /opt/preform
  echo "install_s=$((SECONDS - t))" >/tmp/stage.env
  set +e
  if [ -f /opt/src/.ci-debian-run.sh ]; then  # --run CMD
    bash /opt/src/.ci-debian-run.sh
    exit $?
  fi
  du -sx --block-size=1M / 2>/dev/null | awk '{print "disk_mb=" $1}' >>/tmp/stage.env
  python -c 'import dolfinx, petsc4py, sys
print(f"versions=\"DOLFINx {dolfinx.__version__}, petsc4py {petsc4py.__version__}, "
      f"Python {sys.version.split()[0]}\"")' >>/tmp/stage.env
  t=$SECONDS
  python -m pytest -q -m "not slow" --color=no tests 2>&1 | tee /tmp/serial.log
  echo "serial_rc=${PIPESTATUS[0]} serial_s=$((SECONDS - t))" >>/tmp/stage.env
  grep -E '[0-9]+ (passed|failed)' /tmp/serial.log | tail -1 \
    | sed 's/"//g; s/^/serial_summary="/; s/$/"/' >>/tmp/stage.env
  if [ "$PREFORM_DEBIAN_NP" != 0 ]; then
    t=$SECONDS
    # in batches, each its own mpiexec (one process for the whole suite runs out of
    # MPI communicator ids; see scripts/setup.sh)
    mpi_rc=0
    : >/tmp/mpi.log
    # PREFORM_DEBIAN_MPI_BATCHES (";"-separated) chooses the batches; CI runs the
    # end-to-end cases (tests/regression) only, to stay near its 20 min
    batches="${PREFORM_DEBIAN_MPI_BATCHES:-tests/regression/test_[a-d]*.py;tests/regression/test_e*.py;tests/regression/test_[f-z]*.py;tests/unit/test_[ab]*.py;tests/unit/test_c*.py;tests/unit/test_[d-m]*.py;tests/unit/test_[n-r]*.py;tests/unit/test_[s-z]*.py}"
    IFS=';' read -r -a batch_list <<<"$batches"
    for batch in "${batch_list[@]}"; do
      # shellcheck disable=SC2086  # the glob expands here, to a list of test files
      mpiexec -n "$PREFORM_DEBIAN_NP" python scripts/pytest_mpi.py -q -m "not slow" \
        --color=no $batch 2>&1 | tee -a /tmp/mpi.log
      rc=${PIPESTATUS[0]}
      [ "$rc" = 0 ] || mpi_rc=$rc
    done
    echo "mpi_rc=$mpi_rc mpi_s=$((SECONDS - t))" >>/tmp/stage.env
    grep -Eo '[0-9]+ (passed|failed|skipped)' /tmp/mpi.log \
      | awk '{n[$2] += $1} END {printf "mpi_summary=\"%d passed, %d failed, %d skipped in %d batch(es)\"\n", n["passed"], n["failed"], n["skipped"], nb}' nb="${#batch_list[@]}" >>/tmp/stage.env
  fi
  cp /tmp/stage.env /opt/src/.stage.env
  exit 0
fi

# --- the root ----------------------------------------------------------------------------
[ "$(id -u)" = 0 ] || skip "not running as root (debootstrap, chroot and mount need root)"
command -v unshare >/dev/null && command -v chroot >/dev/null \
  || skip "unshare or chroot missing on this host"
mkdir -p "$(dirname "$ROOT")"
exec 9>"$ROOT.lock"
flock 9  # one stage at a time per root

root_s=cached
if [ ! -f "$OK_STAMP" ]; then
  if ! command -v debootstrap >/dev/null; then
    say "installing debootstrap on the host"
    { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap \
        || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
             apt-get install -y -qq debootstrap; }; } >/dev/null 2>&1
    command -v debootstrap >/dev/null \
      || skip "debootstrap is not installed and apt-get could not install it (no network?)"
  fi
  [ -f /usr/share/debootstrap/scripts/trixie ] \
    || skip "this host's debootstrap does not know Debian trixie"
  say "no cached root at $ROOT: debootstrap --variant=minbase trixie from $MIRROR"
  rm -rf "$ROOT.partial"
  t=$SECONDS
  if ! debootstrap --variant=minbase trixie "$ROOT.partial" "$MIRROR" \
      >"$ROOT.debootstrap.log" 2>&1; then
    tail -5 "$ROOT.debootstrap.log" >&2
    rm -rf "$ROOT.partial"
    skip "debootstrap of Debian trixie from $MIRROR failed (no network?); log: $ROOT.debootstrap.log"
  fi
  rm -rf "$ROOT"
  mv "$ROOT.partial" "$ROOT"
  touch "$OK_STAMP"
  root_s="made in $((SECONDS - t)) s"
  say "root $root_s"
else
  say "using the cached root $ROOT (delete it to rebuild)"
fi

# --- the source, DNS ---------------------------------------------------------------------
rm -rf "$ROOT/opt/src"
mkdir -p "$ROOT/opt/src"
tar -C "$REPO" --exclude=./.venv --exclude=./.git --exclude=./results \
  --exclude=__pycache__ --exclude='*.egg-info' --exclude=./build -cf - . \
  | tar -C "$ROOT/opt/src" -xf -
cp -L /etc/resolv.conf "$ROOT/etc/resolv.conf" 2>/dev/null || true
cp -L /etc/hosts "$ROOT/etc/hosts" 2>/dev/null || true
if [ "${1:-}" = --run ]; then
  shift
  printf '%s\n' "$*" >"$ROOT/opt/src/.ci-debian-run.sh"
fi

# --- install and test in the root, in a private mount namespace ---------------------------
in_namespace() {
  local root="$1" np="$2" batches="$3"
  mounted=()  # global: the EXIT trap runs after this function has returned
  cleanup() {
    local i n=0
    for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do
      umount -l "${mounted[i]}" 2>/dev/null && n=$((n + 1))
    done
    printf 'ci_debian: unmounted %d of %d mounts from the root\n' "$n" "${#mounted[@]}" >&2
  }
  trap cleanup EXIT
  mount -t proc proc "$root/proc" && mounted+=("$root/proc")
  mount -t sysfs sysfs "$root/sys" && mounted+=("$root/sys")
  mount --bind /dev "$root/dev" && mounted+=("$root/dev")
  mount --bind /dev/pts "$root/dev/pts" && mounted+=("$root/dev/pts")
  mount -t tmpfs -o size=2g tmpfs "$root/dev/shm" && mounted+=("$root/dev/shm")
  mount -t tmpfs -o size=4g tmpfs "$root/tmp" && mounted+=("$root/tmp")
  # Open MPI as root, on one node: shared memory only
  chroot "$root" /usr/bin/env -i PATH=/opt/preform/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    HOME=/root LANG=C.UTF-8 TMPDIR=/tmp MPLBACKEND=Agg \
    OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_btl=self,sm \
    PRTE_MCA_rmaps_default_mapping_policy=:oversubscribe \
    PREFORM_DEBIAN_NP="$np" ${batches:+PREFORM_DEBIAN_MPI_BATCHES="$batches"} \
    /bin/bash /opt/src/scripts/ci_debian.sh --in-root
}

rm -f "$ROOT/opt/src/.stage.env"
unshare --mount --propagation private \
  bash -c "$(declare -f in_namespace); in_namespace '$ROOT' '$NP' '${PREFORM_DEBIAN_MPI_BATCHES:-}'"
rc=$?
if [ -f "$ROOT/opt/src/.ci-debian-run.sh" ]; then
  say "--run: exit $rc"
  exit "$rc"
fi
if [ ! -f "$ROOT/opt/src/.stage.env" ]; then
  banner "FAILED: the install in the root or the chroot itself failed (exit $rc); see above."
  exit 1
fi
serial_rc=1 mpi_rc=0 install_s=? serial_s=? mpi_s="not run" disk_mb=? versions=?
serial_summary=? mpi_summary="not run (PREFORM_DEBIAN_NP=0)"
# shellcheck disable=SC1091
. "$ROOT/opt/src/.stage.env"
status=PASSED
{ [ "$serial_rc" = 0 ] && [ "$mpi_rc" = 0 ]; } || status=FAILED
banner "$status on $versions" \
  "root $ROOT: $root_s, ${disk_mb} MB; install: ${install_s} s" \
  "serial tests: ${serial_s} s, mpiexec -n $NP tests: ${mpi_s} s; stage: $((SECONDS - T0)) s" \
  "serial: $serial_summary (exit $serial_rc)" \
  "np=$NP:   $mpi_summary (exit $mpi_rc)"
[ "$status" = PASSED ]
