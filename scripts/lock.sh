#!/usr/bin/env bash
# `make lock`: refresh requirements.lock, the exact versions the suite passed with, from the
# project's declared ranges (pyproject.toml, with the dev and dask extras), by pip-tools.
# Existing pins are kept where they still fit; LOCK_UPGRADE=1 takes the newest allowed.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
# pyrender 0.1.45 pins PyOpenGL==3.1.0, which cannot open an OSMesa context; the lock
# records the working version instead, and the bootstrap installs the lock with --no-deps.
PYOPENGL_OVERRIDE=3.1.10

cp requirements.lock requirements.lock.tmp 2>/dev/null || true  # pip-compile keeps pins it can
CUSTOM_COMPILE_COMMAND="make lock" "$VENV/bin/pip-compile" --quiet --extra dev --extra dask \
    --strip-extras --no-emit-index-url --no-emit-find-links --no-emit-trusted-host \
    ${LOCK_UPGRADE:+--upgrade} --output-file requirements.lock.tmp pyproject.toml 2>/dev/null
sed -E "s/^pyopengl==3\.1\.0$/pyopengl==${PYOPENGL_OVERRIDE}\n    # overridden by scripts\/lock.sh: pyrender pins PyOpenGL==3.1.0, which cannot open an\n    # OSMesa context; installed with --no-deps, so the pin does not fight it/" \
    requirements.lock.tmp > requirements.lock.new
rm requirements.lock.tmp
grep -q "^pyopengl==${PYOPENGL_OVERRIDE}$" requirements.lock.new \
    || { echo "lock: PyOpenGL override not applied" >&2; rm requirements.lock.new; exit 1; }
mv requirements.lock.new requirements.lock
echo "lock: requirements.lock has $(grep -c '^[a-z0-9]' requirements.lock) packages"
