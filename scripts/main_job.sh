#!/usr/bin/env bash
# The main job from a fresh clone: set up, render the Cornell box through the BBH, diff it
# against Mitsuba (Embree) and embreex, and write the comparison report into out/.
# REPORT=full runs the full-size report (about 15-20 minutes on 2 cores) instead of --quick.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p out
.venv/bin/bbh render scenes/cbox.xml -o out/cbox.exr --spp 64 --res 256
.venv/bin/bbh diff scenes/cbox.xml --out out/diff
if [ "${REPORT:-quick}" = full ]; then
  .venv/bin/bbh report --out out/report
else
  .venv/bin/bbh report --quick --out out/report
fi
echo "done: out/cbox.png, out/diff/, out/report/index.html"
