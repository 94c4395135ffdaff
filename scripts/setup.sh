#!/usr/bin/env bash
# Set up the Debian/Ubuntu leg: apt packages, .venv from /usr/bin/python3 with the
# system site packages (dolfinx 0.5.2 on Debian 12), the package installed editable.
#
# Idempotent: when everything is already there it only checks (a few seconds).
# Usage: bash scripts/setup.sh        (VENV=.venv by default)
set -euo pipefail

here=${BASH_SOURCE[0]%/*}
[[ "$here" == "${BASH_SOURCE[0]}" ]] && here=.
cd "$here/.."
VENV=${VENV:-.venv}
SYS_PY=${SYS_PY:-/usr/bin/python3}  # only overridden by tests of this script
STAMP="$VENV/.vnode-setup"

# Debian package names; the tests need the last four lines' worth.
APT_PACKAGES=(
  python3-dolfinx python3-gmsh python3-meshio python3-scipy python3-matplotlib python3-tqdm
  mpi-default-bin gcc
  python3-venv python3-pip python3-setuptools python3-wheel
  python3-pytest python3-pytest-timeout python3-pytest-xdist python3-hypothesis
)

say() { echo "setup: $*"; }
die() { echo "setup: $*" >&2; exit 1; }

# 1. Debian packages -------------------------------------------------------------------
command -v dpkg-query >/dev/null 2>&1 \
  || die "dpkg-query not found: this set-up is for Debian/Ubuntu (apt); on conda or docker install the plugin on top of your own dolfinx as docs/install.md explains."
missing=()
for pkg in "${APT_PACKAGES[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$pkg")
done
if ((${#missing[@]})); then
  command -v apt-get >/dev/null 2>&1 \
    || die "apt-get not found, but these Debian packages are missing: ${missing[*]}; install them with your package manager or see docs/install.md."
  if [[ $(id -u) -eq 0 ]]; then
    SUDO=()
  elif command -v sudo >/dev/null 2>&1; then
    SUDO=(sudo)
  else
    die "missing Debian packages (${missing[*]}) and no sudo to install them: run 'apt-get install ${missing[*]}' as root, then this again."
  fi
  say "installing Debian packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  "${SUDO[@]}" apt-get update -q \
    || die "'apt-get update' failed: check the network and the apt sources, then run this again."
  "${SUDO[@]}" apt-get install -y -q "${missing[@]}" \
    || die "'apt-get install ${missing[*]}' failed (dolfinx packages need Debian 12+ or Ubuntu 22.04+; see docs/install.md)."
fi

# 2. The virtual environment ---------------------------------------------------------
[[ -x "$SYS_PY" ]] \
  || die "$SYS_PY not found: the Debian dolfinx is only visible to the system Python; install python3 with apt-get."
if [[ -x "$VENV/bin/python" ]] && ! "$VENV/bin/python" -c 'import sys; sys.exit(sys.base_prefix != "/usr")' 2>/dev/null; then
  say "$VENV was not made from $SYS_PY; recreating it"
  rm -rf "$VENV"
  rm -f "$STAMP"
fi
if [[ ! -x "$VENV/bin/python" ]]; then
  say "creating $VENV from $SYS_PY (with system site packages)"
  "$SYS_PY" -m venv --system-site-packages "$VENV" \
    || die "'$SYS_PY -m venv' failed: install python3-venv with apt-get."
  rm -f "$STAMP"
fi

# 3. The package, editable (no dependencies from PyPI: numpy and dolfinx stay Debian's) --
want="$(cat pyproject.toml | sha1sum | cut -d' ' -f1) $PWD"
if [[ ! -f "$STAMP" || "$(cat "$STAMP")" != "$want" ]]; then
  "$VENV/bin/python" -c 'from mpi4py import MPI; import dolfinx' 2>/dev/null \
    || die "dolfinx does not import in $VENV: check that python3-dolfinx is installed for $SYS_PY."
  say "installing vnode_dolfinx (editable) into $VENV"
  "$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation --no-index -e . \
    || die "'pip install -e .' failed in $VENV (see the output above)."
  echo "$want" >"$STAMP"
fi
# 4. Optional: ipctk for collisions.ipc_backend (the `ipc` extra). --no-deps keeps
#    Debian's numpy and scipy (ipctk needs nothing else); failure only warns.
if [[ "${VNODE_NO_IPCTK:-}" != 1 ]] && ! "$VENV/bin/python" -c 'import ipctk' 2>/dev/null; then
  say "installing ipctk (optional collision backend) into $VENV"
  "$VENV/bin/python" -m pip install -q --no-deps 'ipctk>=1.6' \
    || say "warning: 'pip install ipctk' failed; the ipctk backend and its tests are skipped"
fi
say "ready: $VENV ($("$VENV/bin/python" -c 'import dolfinx; print("dolfinx", dolfinx.__version__)'))"
