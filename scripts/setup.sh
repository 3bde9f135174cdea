#!/usr/bin/env bash
# Sets up mitsuba-bbh from a fresh clone: a virtual environment in .venv with the package
# (compiled C++ core; CUDA kernels too when nvcc is found) and its test extras, and the
# project meshes in scenes/meshes/. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
# The bbh Mitsuba shape plugin compiles against the mitsuba wheel's headers, which include
# tsl/robin_map.h; the wheel does not ship it and Debian's robin-map-dev has the same layout.
if [ ! -f /usr/include/tsl/robin_map.h ]; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq > /dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq robin-map-dev > /dev/null
  else
    echo "error: tsl/robin_map.h is missing: run 'sudo apt-get install robin-map-dev' (Debian/Ubuntu) first" >&2
    exit 1
  fi
fi
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[test]"
# Meshes: the bunny and Suzanne are third-party files, not committed. Inside this
# workplace they sit in ../shared/meshes; elsewhere see scenes/meshes/README.md.
mkdir -p scenes/meshes
if [ -d ../shared/meshes ]; then
  cp -f ../shared/meshes/* scenes/meshes/
fi
for m in bunny.ply suzanne.obj; do
  [ -f "scenes/meshes/$m" ] || echo "warning: scenes/meshes/$m is missing (see scenes/meshes/README.md)" >&2
done
echo "mitsuba-bbh is set up in .venv ($(.venv/bin/python -c 'import bbh; print(bbh.__version__)'))"
