#!/usr/bin/env bash
# Idempotent set-up on Debian 12 as root: system packages, .venv, the locked environment
# (requirements.lock, exact versions the suite passed with), and the project (editable).
# A second run on a ready machine takes well under a second.
#
#   VENV=.venv-latest LOCK=none bash scripts/bootstrap.sh   # newest allowed versions instead
#   BROWSER=1 bash scripts/bootstrap.sh                     # also Chromium, for the HTML check
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=${VENV:-.venv}
LOCK=${LOCK:-requirements.lock}
STAMP=$VENV/.bootstrap-stamp

# --- system packages: only touch apt when something is actually missing -------------------
apt_packages=(libosmesa6 libgl1)
if [ "${BROWSER:-0}" = 1 ]; then apt_packages+=(chromium); fi
missing=()
for pkg in "${apt_packages[@]}"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" \
        || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "bootstrap: installing ${missing[*]}"
    if [ "$(id -u)" -ne 0 ]; then
        echo "bootstrap: need root to apt-get install ${missing[*]}" >&2
        exit 1
    fi
    # A fresh Debian image has empty package lists: update once, only when installing.
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# --- virtual environment -----------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV"
fi

# Reinstall only when the project metadata, this script or the lock changed.
inputs=(pyproject.toml scripts/bootstrap.sh)
if [ "$LOCK" != none ]; then inputs+=("$LOCK"); fi
want=$(cat "${inputs[@]}" | sha256sum | cut -d' ' -f1)-$LOCK
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
    echo "bootstrap: $VENV is up to date"
    exit 0
fi

"$VENV/bin/python" -m pip install -q --upgrade pip
if [ "$LOCK" = none ]; then
    # The newest versions the project's ranges allow (`make test-latest`): drift shows here
    # before users see it.
    "$VENV/bin/python" -m pip install -q -e ".[dev,dask]"
    # pyrender 0.1.45 pins PyOpenGL==3.1.0, whose OSMesa platform cannot create a context;
    # pip cannot override a dependency's pin, so the working version goes in afterwards.
    "$VENV/bin/python" -m pip install -q "PyOpenGL>=3.1.5" 2>&1 \
        | grep -v -E "pyrender .* requires PyOpenGL==3.1.0|dependency resolver does not" || true
else
    # Exactly the locked versions. --no-deps: the lock is the whole closure, and it records
    # the PyOpenGL override (see scripts/lock.sh) that pyrender's pin would refuse.
    "$VENV/bin/python" -m pip install -q --no-deps -r "$LOCK"
    "$VENV/bin/python" -m pip install -q --no-deps -e .
fi
"$VENV/bin/python" -c "import OpenGL, sys; v = tuple(map(int, OpenGL.__version__.split('.')[:3])); sys.exit(v < (3, 1, 5))" \
    || { echo "bootstrap: PyOpenGL >= 3.1.5 did not install" >&2; exit 1; }

echo "$want" > "$STAMP"
echo "bootstrap: done ($VENV, ${LOCK})"
