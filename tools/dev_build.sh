#!/usr/bin/env bash
# Build raycam._core in place (src/raycam/_core*.so) for working from a checkout with
# PYTHONPATH=src, without installing. Usage: tools/dev_build.sh [python]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
py=${1:-python3}
cmake -S "$here" -B "$here/build/dev" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE="$(command -v "$py")" >/dev/null
cmake --build "$here/build/dev" -j "${RAYCAM_BUILD_JOBS:-2}"
cp -f "$here"/build/dev/_core*.so "$here/src/raycam/"
