#!/usr/bin/env bash
# Idempotent set-up on Debian 12 as root: system packages, .venv, the project (editable, dev
# extra), and PyOpenGL over pyrender's pin. A second run on a ready machine takes seconds.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=.venv
STAMP=$VENV/.bootstrap-stamp

# --- system packages: only touch apt when something is actually missing -------------------
apt_packages=(libosmesa6 libgl1)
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

# Reinstall only when the project metadata changed since the last successful run.
want=$(cat pyproject.toml scripts/bootstrap.sh | sha256sum | cut -d' ' -f1)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
    echo "bootstrap: .venv is up to date"
    exit 0
fi

"$VENV/bin/python" -m pip install -q --upgrade pip
"$VENV/bin/python" -m pip install -q -e ".[dev,dask]"
# pyrender 0.1.45 pins PyOpenGL==3.1.0, whose OSMesa platform cannot create a context.
# pip has no way to override a dependency's pin, so install the working version over it in
# a second step (pip prints a conflict warning here, which is expected).
"$VENV/bin/python" -m pip install -q "PyOpenGL>=3.1.5" 2>&1 \
    | grep -v -E "pyrender .* requires PyOpenGL==3.1.0|dependency resolver does not" || true
"$VENV/bin/python" -c "import OpenGL, sys; v = tuple(map(int, OpenGL.__version__.split('.')[:3])); sys.exit(v < (3, 1, 5))" \
    || { echo "bootstrap: PyOpenGL >= 3.1.5 did not install" >&2; exit 1; }

echo "$want" > "$STAMP"
echo "bootstrap: done"
