#!/usr/bin/env bash
# The README's two set-up commands, timed, from a fresh clone of HEAD in a fresh virtual
# environment (issue 14, section 5). Prints the wall and CPU time of each command, the
# slowest compile steps of the first build (ninja's log) and how many steps the second
# command recompiled (0 when it reuses the first's build), with the load average before and
# after (on a shared machine wall time follows the load; CPU time much less).
# Usage: benchmarks/bench_install.sh [python3]   (pip's wheel cache is used as it is)
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
py=${1:-python3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
git clone -q "$repo" "$work/raycam"
"$py" -m venv "$work/venv"
# shellcheck disable=SC1091
source "$work/venv/bin/activate"
export PIP_DISABLE_PIP_VERSION_CHECK=1 MPLBACKEND=Agg
cd "$work/raycam"
git log -1 --format='commit %h %s'
echo "before: $(uptime)"
timed() {  # label, command...: wall and CPU (user + sys of the children) seconds
  local label=$1; shift
  /usr/bin/time -f "$label: wall %e s, CPU user %U s + sys %S s" "$@" >"$work/$label.log" 2>&1 ||
    { tail -40 "$work/$label.log"; exit 1; }
  tail -1 "$work/$label.log"
}
timed command1 bash -c 'pip install -q -r requirements-build.txt && pip install -q --no-build-isolation ".[plot]" && raycam calibrate'
log=$(ls build/*/.ninja_log)
steps1=$(grep -vc '^#' "$log")
echo "first build: $steps1 ninja steps; slowest (s):"
grep -v '^#' "$log" | awk '{printf "  %7.1f %s\n", ($2 - $1) / 1000, $4}' | sort -rn | head -5
timed command2-install bash -c 'pip install -q -r requirements-build.txt && pip install -q --no-build-isolation ".[test,bench,vision,plot]"'
steps2=$(( $(grep -vc '^#' "$log") - steps1 ))
echo "second install: $steps2 ninja steps rerun:"
grep -v '^#' "$log" | tail -n "$steps2" | awk '{printf "  %7.1f %s\n", ($2 - $1) / 1000, $4}' | head -5
echo "after: $(uptime)"
