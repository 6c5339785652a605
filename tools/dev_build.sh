#!/usr/bin/env bash
# Build raycam._core in place (src/raycam/_core*.so) for working from a checkout with
# PYTHONPATH=src, without installing. Usage: tools/dev_build.sh [python]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
py=${1:-python3}
cmake -S "$here" -B "$here/build/dev" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE="$(command -v "$py")" >/dev/null
cmake --build "$here/build/dev" -j "${RAYCAM_BUILD_JOBS:-2}"
# a new file renamed over the old one: a Python process that has the old module loaded
# keeps its (unlinked) copy instead of crashing on a file rewritten under it
for so in "$here"/build/dev/_core*.so; do
  cp -f "$so" "$here/src/raycam/.$(basename "$so").tmp"
  mv -f "$here/src/raycam/.$(basename "$so").tmp" "$here/src/raycam/$(basename "$so")"
done
