#!/usr/bin/env bash
# Set up the second test leg: today's dolfinx (0.11, PyPI wheel dolfinx-solver-real,
# with its own PETSc, MPICH and numpy 2) in .venv-latest made from Python >= 3.12.
#
# Idempotent: when the venv is complete it only checks (a few seconds).
# Usage: bash scripts/setup_latest.sh   (PYTHON312=/path/to/python3.12 to choose one)
set -euo pipefail

here=${BASH_SOURCE[0]%/*}
[[ "$here" == "${BASH_SOURCE[0]}" ]] && here=.
cd "$here/.."
VENV=${VENV_LATEST:-.venv-latest}
STAMP="$VENV/.vnode-setup"

say() { echo "setup-latest: $*"; }
die() { echo "setup-latest: $*" >&2; exit 1; }

is_py312() { [[ -n "$1" ]] && "$1" -c 'import sys, venv; sys.exit(sys.version_info[:2] < (3, 12))' >/dev/null 2>&1; }

find_python() {
  local c
  for c in "${PYTHON312:-}" "$(command -v python3.12 || true)" \
           "$HOME"/.pyenv/versions/3.12*/bin/python3.12 \
           /usr/bin/python3.12 /usr/local/bin/python3.12 \
           "$(command -v python3.13 || true)" "$HOME"/.pyenv/versions/3.13*/bin/python3.13; do
    if is_py312 "$c"; then echo "$c"; return 0; fi
  done
  return 1
}

if [[ ! -x "$VENV/bin/python" ]]; then
  PY=$(find_python) \
    || die "no Python >= 3.12 with the venv module found (looked for python3.12 on PATH and in ~/.pyenv/versions/3.12*/bin): install one (e.g. 'pyenv install 3.12', or 'apt-get install python3.12-venv' on Ubuntu 24.04) or set PYTHON312=/path/to/python3.12."
  say "creating $VENV from $PY"
  "$PY" -m venv "$VENV" || die "'$PY -m venv $VENV' failed: the venv module of $PY is not usable."
  rm -f "$STAMP"
fi

want="$(sha1sum pyproject.toml | cut -d' ' -f1) $PWD"
if [[ ! -f "$STAMP" || "$(cat "$STAMP")" != "$want" ]]; then
  say "installing dolfinx-solver-real (about 450 MB, a few minutes the first time) and the package"
  "$VENV/bin/python" -m pip install -q --upgrade pip \
    || die "could not upgrade pip in $VENV: check access to PyPI."
  "$VENV/bin/python" -m pip install -q -e ".[latest,test]" \
    || die "'pip install -e .[latest,test]' failed in $VENV: check access to PyPI (the wheel needs glibc >= 2.34, x86_64 or aarch64)."
  "$VENV/bin/python" -c 'from mpi4py import MPI; import dolfinx, gmsh, meshio, scipy, pytest, tqdm' \
    || die "dolfinx does not import in $VENV after installing it (see the error above)."
  [[ -x "$VENV/bin/mpirun" ]] || die "$VENV/bin/mpirun is missing: the mpich wheel did not install its launcher."
  echo "$want" >"$STAMP"
fi
# Optional: ipctk for collisions.ipc_backend (the `ipc` extra); --no-deps never touches
# the numpy and scipy above. Failure only warns (the backend's tests are then skipped).
if [[ "${VNODE_NO_IPCTK:-}" != 1 ]] && ! "$VENV/bin/python" -c 'import ipctk' 2>/dev/null; then
  say "installing ipctk (optional collision backend) into $VENV"
  "$VENV/bin/python" -m pip install -q --no-deps 'ipctk>=1.6' \
    || say "warning: 'pip install ipctk' failed; the ipctk backend and its tests are skipped"
fi
say "ready: $VENV ($("$VENV/bin/python" -c 'from mpi4py import MPI; import dolfinx; print("dolfinx", dolfinx.__version__)'))"
