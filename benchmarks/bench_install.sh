#!/usr/bin/env bash
# The README's two set-up commands, timed, from a fresh clone of HEAD in a fresh virtual
# environment (issue 14, section 5). Prints the wall and CPU time of each command, the
# slowest compile steps of the first build (ninja's log) and how many steps the second
# command recompiled (0 when it reuses the first's build), with the load average before and
# after (on a shared machine wall time follows the load; CPU time much less).
# With --breakdown the first command runs as its parts, each timed alone: the build tools, the
# runtime dependencies, raycam's own build (every compile, the precompiled header's too, and
# the link timed through a CMake launcher: CPU user + sys per translation unit; pip's
# configure / wheel / install steps are the rest), and `raycam calibrate`.
# Usage: benchmarks/bench_install.sh [--breakdown] [python3]   (pip's wheel cache is used as it is)
set -euo pipefail
breakdown=0
if [ "${1:-}" = --breakdown ]; then breakdown=1; shift; fi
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
timed() {  # label, command...: wall and CPU (user + sys of the children) seconds, peak RSS
  local label=$1; shift
  /usr/bin/time -v -o "$work/$label.time" "$@" >"$work/$label.log" 2>&1 ||
    { tail -40 "$work/$label.log"; exit 1; }
  awk -v label="$label" -F': ' '/User time/ {u = $2} /System time/ {s = $2} /Elapsed/ {w = $2}
    /Maximum resident/ {m = $2} END {n = split(w, a, ":"); w = n == 3 ? a[1] * 3600 + a[2] * 60 + a[3] : a[1] * 60 + a[2]
    printf "%s: wall %.1f s, CPU user %s s + sys %s s, peak RSS %.0f MB\n", label, w, u, s, m / 1024}' "$work/$label.time"
}
if [ "$breakdown" = 1 ]; then
  tus=$work/tu-times.txt
  # the launcher: CPU user, sys and wall of each compile (named by its source) and of the link
  cat >"$work/launch.sh" <<LAUNCH
#!/bin/sh
what=link; for a; do case \$a in *.cc|*.cpp|*.cxx) what=\$a;; esac; done
exec /usr/bin/time -a -o "$tus" -f "%U %S %e \$what" "\$@"
LAUNCH
  chmod +x "$work/launch.sh"
  deps=$(python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; print(' '.join(p['dependencies'] + p['optional-dependencies']['plot']))")
  timed tools pip install -q -r requirements-build.txt
  # shellcheck disable=SC2086
  timed deps pip install -q $deps
  CMAKE_ARGS="-DCMAKE_CXX_COMPILER_LAUNCHER=$work/launch.sh -DCMAKE_CXX_LINKER_LAUNCHER=$work/launch.sh" \
    timed raycam-build pip install -q --no-build-isolation ".[plot]"
  timed calibrate raycam calibrate --out "$work/cal"
  echo "compiles and link (CPU user + sys, wall; s), slowest first:"
  awk '{sub(".*/cpp/", "cpp/", $4); sub(".*/nanobind/", "nanobind/", $4); sub(".*/cmake_pch", "cmake_pch", $4);
        printf "  %6.1f %6.1f %s\n", $1 + $2, $3, $4; cpu += $1 + $2}
       END {printf "  %6.1f        all compiles and the link\n", cpu}' "$tus" | sort -rn
  exit 0
fi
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
