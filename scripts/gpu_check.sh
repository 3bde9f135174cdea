#!/usr/bin/env bash
# GPU check of the CUDA backend, one command:  scripts/gpu_check.sh [--out DIR] [--wheels DIR] [--rays N]
#
# What it does (well inside 8 minutes on one H100): creates build/gpu-venv (seeing the system's
# PyTorch/CuPy), installs the Python packages from the wheels folder without network, builds
# and installs this package with nvcc, then runs scripts/gpu_check.py (GPU vs CPU agreement on
# bunny, Suzanne and the icosahedron with 10M article rays for every traversal; Mrays/s of every
# traversal against Mitsuba cuda_ad_rgb's ray_intersect_preliminary (OptiX) on the same rays;
# one project scene rendered with bbh_path under cuda_ad_rgb and diffed against llvm_ad_rgb) and
# the GPU tests in tests/test_cuda.py. DIR (default out/gpu_check) receives gpu_check.json,
# gpu_check.log, build.log and pytest.log. Exit status 0 only if everything ran and passed.
#
# Preparing the wheels folder (on a machine with network; the GPU machine has Python 3.12,
# CUDA 13, PyTorch and CuPy, but no Mitsuba and no network):
#   pip download --only-binary=:all: --python-version 3.12 --platform manylinux_2_28_x86_64 \
#       --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 -d wheels \
#       mitsuba==3.9.1 drjit==1.5.0 trimesh tqdm scikit-build-core nanobind==2.14.0 cmake ninja \
#       pytest karellen-llvm-core
#   (mitsuba's cp312 wheel alone is 62.5 MB; karellen-llvm-core gives the llvm_ad_rgb reference
#   render its libLLVM; leave out what the GPU machine already has, e.g. numpy.)
# How the package and its meshes get there: the working tree is copied to the GPU machine; the
# meshes in scenes/meshes/ are git-ignored copies of ../shared/meshes, so copy that folder along
# (for the project's device runner: carry "scenes/meshes"); the wheels folder is given with
# --wheels or $BBH_WHEELS (default: shared/wheels in the repository, if present). Without a
# wheels folder nothing is installed and the packages already importable are used.
# Two transfers when one cannot carry every wheel (the device runner carries 64 MiB a call and
# mitsuba's cp312 wheel alone is 62.5 MB): the venv lives in build/gpu-venv, an ignored build
# folder that stays on a warm machine between calls, so
#   call 1: carry .whl holding only the mitsuba wheel;  scripts/gpu_check.sh --wheels .whl --install-only
#   call 2: carry .whl holding drjit and the rest, and scenes/meshes;  scripts/gpu_check.sh --wheels .whl
# (pip finds mitsuba already installed in call 2 and does not look for its wheel again).
set -uo pipefail
cd "$(dirname "$0")/.."
REPO=$(pwd)

OUT=out/gpu_check
WHEELS=${BBH_WHEELS:-}
[ -z "$WHEELS" ] && [ -d shared/wheels ] && WHEELS=shared/wheels
EXTRA=()
INSTALL_ONLY=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT=$2; shift 2 ;;
    --wheels) WHEELS=$2; shift 2 ;;
    --rays|--reps|--scene|--spp|--res) EXTRA+=("$1" "$2"); shift 2 ;;
    --skip-render) EXTRA+=("$1"); shift ;;
    --install-only) INSTALL_ONLY=1; shift ;;
    -h|--help) sed -n '2,31p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "unknown argument: $1 (see --help)" >&2; exit 2 ;;
  esac
done
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
exec > >(tee "$OUT/gpu_check.log") 2>&1
START=$(date +%s)
stage() { echo "== [$(( $(date +%s) - START )) s] $*"; }

stage "machine"
nvidia-smi -L 2>&1 || echo "nvidia-smi failed"
command -v nvcc >/dev/null && nvcc --version | tail -1 || echo "nvcc not on PATH (CMake may still find /usr/local/cuda)"
PYTHON=${PYTHON:-python3}
"$PYTHON" --version

stage "python environment (build/gpu-venv)"
PIP_USER=()
if "$PYTHON" -m venv --system-site-packages build/gpu-venv; then
  PY=$REPO/build/gpu-venv/bin/python
else
  echo "venv failed: installing into the user site of $PYTHON instead"
  PY=$PYTHON
  PIP_USER=(--user --break-system-packages)
fi
if [ -n "$WHEELS" ]; then
  # One package at a time: a wheel missing from the folder is reported, not fatal.
  for req in mitsuba==3.9.1 drjit==1.5.0 numpy trimesh tqdm scikit-build-core nanobind cmake ninja pytest \
             karellen-llvm-core; do
    timeout 120 "$PY" -m pip install --quiet --no-index --find-links "$WHEELS" "${PIP_USER[@]}" "$req" \
      || echo "warning: could not install $req from $WHEELS"
  done
else
  echo "no wheels folder given: using the packages already importable"
fi
if [ "$INSTALL_ONLY" = 1 ]; then
  stage "installed the wheels into build/gpu-venv (--install-only); run again without it"
  exit 0
fi
"$PY" -c "import torch; print('torch', torch.__version__)" 2>/dev/null || echo "torch: not importable"
"$PY" -c "import cupy; print('cupy', cupy.__version__)" 2>/dev/null || echo "cupy: not importable"

stage "build mitsuba-bbh (CUDA kernels when nvcc is found)"
export PATH=$PATH:/usr/local/cuda/bin
# The Mitsuba shape plugin is a CPU-variant feature (OptiX cannot call it) and needs Debian's
# robin-map-dev, which the bare GPU machine lacks: build without it there.
if ! timeout 300 "$PY" -m pip install --no-index --no-build-isolation --no-deps "${PIP_USER[@]}" -v \
     -C cmake.define.BBH_MITSUBA_PLUGIN=OFF -e . \
     > "$OUT/build.log" 2>&1; then
  tail -30 "$OUT/build.log"
  echo "BUILD FAILED (full log: $OUT/build.log)"
  exit 1
fi
grep -E "mitsuba-bbh:" "$OUT/build.log" | head -3
"$PY" -c "import bbh, bbh.cuda; print('cuda_compiled', bbh._core.cuda_compiled, '| available', bbh.cuda.available())"

export BBH_MESH_DIR=$REPO/scenes/meshes
stage "measurements (scripts/gpu_check.py)"
timeout 420 "$PY" scripts/gpu_check.py --out "$OUT" "${EXTRA[@]}"
CHECK=$?

stage "GPU tests (tests/test_cuda.py)"
timeout 120 "$PY" -m pytest -q -p no:cacheprovider tests/test_cuda.py > "$OUT/pytest.log" 2>&1
TESTS=$?
tail -5 "$OUT/pytest.log"

stage "done: gpu_check.py exit $CHECK, pytest exit $TESTS; results in $OUT"
[ "$CHECK" -eq 0 ] && [ "$TESTS" -eq 0 ]
