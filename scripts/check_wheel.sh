#!/usr/bin/env bash
# CI check that a plain (non-editable) install works outside the checkout: builds a wheel,
# installs it into a fresh venv in a temporary folder, and from another temporary folder runs
# `bbh bench --table`, `bbh render` of a project scene copied there, and `bbh report --quick`.
# The meshes come from the checkout's scenes/meshes through BBH_MESH_DIR (not from the tree).
# Usage: bash scripts/check_wheel.sh   (PYTHON=python3 by default; pip's cache is reused)
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$(pwd)
PYTHON=${PYTHON:-python3}
TMP=$(mktemp -d "${TMPDIR:-/tmp}/bbh-wheel-check.XXXXXX")
trap 'rm -rf "$TMP"' EXIT

# Built by the checkout's venv (a recent pip) in a build folder of its own, so that the
# checkout's build/ (the editable install's) is left alone; CPU-only, which is what the commands
# below run (scripts/gpu_check.sh checks the CUDA build).
BUILD_PY=$PYTHON
[ -x "$REPO/.venv/bin/python" ] && BUILD_PY="$REPO/.venv/bin/python"
echo "check_wheel: building the wheel"
"$BUILD_PY" -m pip wheel --quiet --no-deps -C build-dir="$TMP/build" -C cmake.define.BBH_CUDA=OFF \
  --wheel-dir "$TMP/dist" "$REPO"
WHEEL=$(ls "$TMP"/dist/mitsuba_bbh-*.whl)
# What the wheel holds: bbh, bbh.comparisons and the project scenes; no top-level comparisons,
# no third-party meshes.
"$PYTHON" - "$WHEEL" <<'PY'
import sys, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
assert top == {"bbh"}, f"top-level entries in the wheel: {sorted(top)}"
for need in ("bbh/comparisons/__init__.py", "bbh/comparisons/stability/__init__.py", "bbh/scenes/cbox.xml",
             "bbh/scenes/assets/sky.exr", "bbh/comparisons/report/template.html", "bbh/plugins/bbh.so"):
    assert need in names, f"{need} is not in the wheel"
meshes = [n for n in names if n.startswith("bbh/scenes/meshes/") and not n.endswith("README.md")]
assert not meshes, f"third-party meshes in the wheel: {meshes}"
print(f"check_wheel: {sys.argv[1].rsplit('/', 1)[-1]}: {len(names)} files, top level {sorted(top)}")
PY

echo "check_wheel: installing it into a fresh venv"
"$PYTHON" -m venv "$TMP/venv"
"$TMP/venv/bin/python" -m pip install --quiet --upgrade pip
"$TMP/venv/bin/python" -m pip install --quiet "$WHEEL"

RUN="$TMP/run"
mkdir -p "$RUN"
cp "$REPO/scenes/cbox.xml" "$RUN/"
export BBH_MESH_DIR="$REPO/scenes/meshes"
cd "$RUN"
BBH="$TMP/venv/bin/bbh"
"$TMP/venv/bin/python" - <<'PY'
import importlib.util, sys
import bbh, bbh.comparisons
assert "site-packages" in bbh.__file__ and "site-packages" in bbh.comparisons.__file__, (bbh.__file__,)
assert importlib.util.find_spec("comparisons") is None, "a top-level comparisons package is installed"
print("check_wheel: bbh from", bbh.__file__)
PY
echo "check_wheel: bbh bench --table --rays 2000"
"$BBH" bench --table --rays 2000 > bench.txt
grep -q "hit rates: bunny" bench.txt
echo "check_wheel: bbh render cbox.xml (copied to $RUN)"
"$BBH" render cbox.xml --res 32 --spp 4 -o "$RUN/out/cbox.exr" > render.txt
test -s "$RUN/out/cbox.exr" && test -s "$RUN/out/cbox.png"
# The shape plugin found the wheels' libraries through its $ORIGIN rpath, not the build's paths.
grep -q "shape plugin" render.txt && grep -q "mesh BBH .*used" render.txt
PLUGIN=$("$TMP/venv/bin/python" -c "from bbh.mitsuba.shape_plugin import plugin_file; print(plugin_file())")
if readelf -d "$PLUGIN" | grep -E "R(UN)?PATH" | grep -q "pip-build-env\|$TMP/build"; then
  echo "check_wheel: the plugin's rpath points into the build environment" >&2; exit 1
fi
CORPUS="$REPO/data/mitsuba-test-scenes/tests/scenes"
if [ -d "$CORPUS" ]; then
  echo "check_wheel: bbh validate (two of Mitsuba's render-test scenes, low budget)"
  "$BBH" validate "$CORPUS/spot_light" "$CORPUS/floating_sphere" --spp-budget 20000 --no-progress \
    --out "$RUN/validate" > validate.txt
  grep -q "PASSED" validate.txt && test -s "$RUN/validate/summary.json" && test -s "$RUN/validate/index.html"
fi
echo "check_wheel: bbh report --quick"
"$BBH" report --quick --no-progress --out "$RUN/report" > report.txt
test -s "$RUN/report/index.html" && test -s "$RUN/report/results.json"
"$TMP/venv/bin/python" - "$RUN/report/results.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
assert not r["failed"], r["failed"]
assert r["meta"]["git"] is None, r["meta"]["git"]  # outside a checkout: no git metadata, no error
print("check_wheel: report sections", {s["id"]: s["status"] for s in r["sections"]})
PY
echo "check_wheel: passed"
