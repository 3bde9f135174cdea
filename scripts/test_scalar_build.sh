#!/usr/bin/env bash
# Builds the core with BBH_SIMD=OFF (the scalar loops the GPU runs, no SSE/AVX anywhere) in a
# scratch folder and runs the core tests against that build instead of the installed one.
# Usage: scripts/test_scalar_build.sh [pytest args]   (needs .venv from scripts/setup.sh)
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PY="$ROOT/.venv/bin/python"
WORK="${BBH_SCALAR_BUILD_DIR:-$(mktemp -d)}"
cmake -S "$ROOT" -B "$WORK/build" -G Ninja -DBBH_SIMD=OFF -DBBH_CUDA=OFF -DCMAKE_BUILD_TYPE=Release \
  -DPython_EXECUTABLE="$PY" >/dev/null
cmake --build "$WORK/build" -j"$(nproc)" >/dev/null
# The installed layout (pyproject.toml: wheel.packages): bbh, bbh.comparisons and bbh/scenes.
rm -rf "$WORK/pkg" && mkdir -p "$WORK/pkg"
cp -r "$ROOT/plugin/bbh" "$WORK/pkg/"
cp -r "$ROOT/comparisons" "$WORK/pkg/bbh/comparisons"
cp -r "$ROOT/scenes" "$WORK/pkg/bbh/scenes"
rm -f "$WORK"/pkg/bbh/_core*.so
cp "$WORK"/build/_core*.so "$WORK/pkg/bbh/"
cd "$ROOT"
if [ $# -eq 0 ]; then set -- tests/test_core_agreement.py tests/test_core_inactive.py tests/test_core_isa.py tests/test_stability.py; fi
BBH_MESH_DIR="${BBH_MESH_DIR:-$ROOT/scenes/meshes}" "$PY" - "$WORK/pkg" "$@" <<'PYEOF'
import sys
# The editable install's finder would load the installed _core: drop it, put the scalar build first.
sys.meta_path = [f for f in sys.meta_path if "editable" not in type(f).__module__.lower()]
sys.path.insert(0, sys.argv[1])
import bbh
from bbh import _core
assert _core.supported_isas() == ["scalar", "default"], _core.supported_isas()
print(f"scalar build: {_core.__file__} (ISAs {_core.supported_isas()})", flush=True)
import pytest
sys.exit(pytest.main(["-q", "-p", "no:cacheprovider", *sys.argv[2:]]))
PYEOF
