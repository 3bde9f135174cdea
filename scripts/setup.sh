#!/usr/bin/env bash
# Sets up mitsuba-bbh from a fresh clone: a virtual environment in .venv with the package
# (compiled C++ core; CUDA kernels too when nvcc is found) and its test extras, and the
# project meshes in scenes/meshes/. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
# The bbh Mitsuba shape plugin compiles against the mitsuba wheel's headers, which include
# tsl/robin_map.h; the wheel does not ship it and Debian's robin-map-dev has the same layout.
# The core's SIMD traversal units build with clang++ where it is installed (faster code than
# GCC's: README, "The SIMD units' compiler"); without it GCC builds them, as it does the rest.
# As root with apt-get, both are installed where missing; clang is optional: if it cannot be
# installed, the build goes on with GCC.
if [ "$(id -u)" = 0 ] && command -v apt-get > /dev/null &&
   { [ ! -f /usr/include/tsl/robin_map.h ] || ! command -v clang++ > /dev/null; }; then
  apt-get update -qq > /dev/null || true
  [ -f /usr/include/tsl/robin_map.h ] || DEBIAN_FRONTEND=noninteractive apt-get install -y -qq robin-map-dev > /dev/null
  command -v clang++ > /dev/null || DEBIAN_FRONTEND=noninteractive apt-get install -y -qq clang > /dev/null ||
    echo "note: 'apt-get install clang' failed: GCC builds the SIMD traversal units" >&2
fi
if [ ! -f /usr/include/tsl/robin_map.h ]; then
  echo "error: tsl/robin_map.h is missing: run 'sudo apt-get install robin-map-dev' (Debian/Ubuntu) first" >&2
  exit 1
fi
command -v clang++ > /dev/null ||
  echo "note: clang++ not found: GCC builds the SIMD traversal units ('sudo apt-get install clang' for faster ones)" >&2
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
# Mitsuba's render-test scenes with their references (bbh validate's corpus, third-party data,
# not committed): copied from ../shared/mitsuba-test-scenes into data/ (git-ignored), writable.
if [ -d ../shared/mitsuba-test-scenes ]; then
  mkdir -p data
  if [ -d data/mitsuba-test-scenes ]; then chmod -R u+w data/mitsuba-test-scenes && rm -rf data/mitsuba-test-scenes; fi
  cp -R ../shared/mitsuba-test-scenes data/mitsuba-test-scenes
  chmod -R u+w data/mitsuba-test-scenes
fi
[ -d data/mitsuba-test-scenes/tests/scenes ] || echo "warning: data/mitsuba-test-scenes is missing (Mitsuba's render-test scenes: see data/README.md)" >&2
for m in bunny.ply suzanne.obj; do
  [ -f "scenes/meshes/$m" ] || echo "warning: scenes/meshes/$m is missing (see scenes/meshes/README.md)" >&2
done
echo "mitsuba-bbh is set up in .venv ($(.venv/bin/python -c 'import bbh; print(bbh.__version__)'))"
