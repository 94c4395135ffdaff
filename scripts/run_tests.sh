#!/usr/bin/env bash
# Run the whole test suite on one stack: serially (on both cores, with pytest-xdist),
# under mpirun -n 2 (the tests that involve a communicator), and the tests marked for
# 3 ranks under mpirun -n 3.
#
# Usage: bash scripts/run_tests.sh PYTHON MPIRUN [pytest args...]
#   PYTHON  the venv's python (.venv/bin/python or .venv-latest/bin/python)
#   MPIRUN  the launcher of that Python's MPI (/usr/bin/mpirun, .venv-latest/bin/mpirun)
# Environment: SERIAL_ONLY=1 skips the MPI legs; TESTS (default "tests");
#   TEST_WORKERS (default 2): pytest-xdist processes of the serial leg (1: none);
#   LEG_TIMEOUT (default 1500 s): a leg still running then is killed and fails. A hang
#   inside compiled code (an MPI collective) holds the GIL, so pytest-timeout's thread
#   cannot end it; this outer timeout can.
set -uo pipefail

PY=${1:?usage: run_tests.sh PYTHON MPIRUN [pytest args...]}
MPIRUN=${2:?usage: run_tests.sh PYTHON MPIRUN [pytest args...]}
shift 2
TESTS=${TESTS:-tests}
# Absolute paths: tests start mpirun from other working directories.
abspath() { if [[ "$1" == */* && -e "$1" ]]; then echo "$(cd "${1%/*}" && pwd)/${1##*/}"; else echo "$1"; fi; }
PY=$(abspath "$PY")
MPIRUN=$(abspath "$MPIRUN")
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export VNODE_MPIRUN="$MPIRUN" MPLBACKEND=Agg PYTHONDONTWRITEBYTECODE=1

# Open MPI needs --oversubscribe for more ranks than cores; MPICH's hydra allows it.
# Waiting ranks yield the core instead of spinning (2 cores, up to 3 ranks).
OVERSUB=()
if "$MPIRUN" --version 2>&1 | grep -qi "open mpi\|open-mpi\|openrte"; then
  OVERSUB=(--oversubscribe)
  export OMPI_MCA_mpi_yield_when_idle=1
fi

# The serial leg runs one test file per xdist worker at a time (--dist loadfile: a
# file's module fixtures and cached demo runs stay in one process). Independent
# processes then JIT-compile the same forms at once; dolfinx lets the second wait for
# the first only `timeout` seconds (10 by default), too short for a loaded machine:
# raise it for this run (dolfinx 0.5 reads dolfinx_jit_parameters.json, 0.6+
# dolfinx_jit_options.json, from $XDG_CONFIG_HOME/dolfinx).
XDIST=()
if [[ "${TEST_WORKERS:-2}" -gt 1 ]] && "$PY" -c "import xdist" 2>/dev/null; then
  XDIST=(-n "${TEST_WORKERS:-2}" --dist loadfile)
  XDG_CONFIG_HOME=$(mktemp -d)
  export XDG_CONFIG_HOME
  trap 'rm -rf "$XDG_CONFIG_HOME"' EXIT
  mkdir -p "$XDG_CONFIG_HOME/dolfinx"
  for name in dolfinx_jit_parameters.json dolfinx_jit_options.json; do
    echo '{"timeout": 600}' >"$XDG_CONFIG_HOME/dolfinx/$name"
  done
fi

status=0
# run NAME ALLOW_NONE CMD...: pytest's exit code 5 (no tests collected) is fine only
# where a subset of the suite may legitimately be empty.
run() {
  local name=$1 allow_none=$2
  shift 2
  echo "=== $name: $*"
  local t0=$SECONDS
  timeout --kill-after=30 "${LEG_TIMEOUT:-1500}" "$@"
  local rc=$?
  if [[ $rc -eq 124 || $rc -eq 137 ]]; then
    echo "=== $name: killed after ${LEG_TIMEOUT:-1500} s (a hang?)"
  fi
  if [[ $rc -eq 5 && $allow_none -eq 1 ]]; then
    echo "=== $name: no tests collected for this leg (fine)"
    rc=0
  fi
  echo "=== $name: exit $rc after $((SECONDS - t0)) s"
  [[ $rc -eq 0 ]] || status=1
}

PYTEST_MPI=(-m mpi4py -m pytest -q --color=no -p no:cacheprovider)
run "serial" 0 "$PY" -m pytest -q "${XDIST[@]}" "$TESTS" "$@"
if [[ "${SERIAL_ONLY:-0}" != 1 ]]; then
  run "mpirun -n 2" 1 "$MPIRUN" -n 2 "$PY" "${PYTEST_MPI[@]}" -m "not slow" "$TESTS" "$@"
  run "mpirun -n 3" 1 "$MPIRUN" -n 3 "${OVERSUB[@]}" "$PY" "${PYTEST_MPI[@]}" --only-mpi \
    -m "not slow" "$TESTS" "$@"
fi
exit $status
