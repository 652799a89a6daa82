#!/usr/bin/env bash
# Peak resident memory of the svodag executables -> the tables of docs/memory.md
#   bench/memory/run.sh [BUILD_DIR] [BEFORE_BUILD_DIR]
# BEFORE_BUILD_DIR: a build of another commit (e.g. one before the heavy
# libraries left svodag's link), measured beside this one in the first table.
# Environment (defaults in brackets):
#   BUDGETS  the --memory of the depth sweep    [64M 128M 256M 512M 1G]
#   DEPTHS   depths of the sweep                [12]
#   THREADS  --threads of every build           [2]
# Every run is under /usr/bin/time (its maximum resident set, from outside);
# the builds are of data/bunny.ply. Prints two Markdown tables.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
build=${1:-$top/build}
before=${2:-}
budgets=(${BUDGETS:-64M 128M 256M 512M 1G})
depths=(${DEPTHS:-12})
threads=${THREADS:-2}
mesh="$top/data/bunny.ply"
[ -x "$build/apps/svodag" ] || { echo "run.sh: $build/apps/svodag is missing; build first" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Peak RSS in kB of a command (stdout and stderr to $work/out).
peak_kb() {
  /usr/bin/time -f "%M" -o "$work/rss" "$@" >"$work/out" 2>&1 || { cat "$work/out" >&2; exit 1; }
  cat "$work/rss"
}
mb() { echo $(( ($1 + 512) / 1024 )); }
bytes() {  # 64M -> bytes (K, M, G powers of 1024, as --memory reads them)
  local n=${1%[KMG]} unit=${1: -1}
  case $unit in K) echo $((n << 10)) ;; M) echo $((n << 20)) ;; G) echo $((n << 30)) ;; *) echo "$1" ;; esac
}

echo "| executable | shared libraries (ldd) | --help peak RSS |"
echo "|---|---|---|"
row() {  # label, binary
  echo "| $1 | $(ldd "$2" | wc -l) | $(mb "$(peak_kb "$2" --help)") MB |"
}
if [ -n "$before" ]; then row "svodag ($before)" "$before/apps/svodag"; fi
for exe in svodag svodag-vdb svodag-render svodag-serve; do  # the helpers are absent from builds before them
  if [ -x "$build/apps/$exe" ]; then row "$exe" "$build/apps/$exe"; fi
done
echo

echo "| --memory | depth | threads | peak RSS (time) | build's own report | peak RSS / --memory |"
echo "|---|---|---|---|---|---|"
build_row() {  # depth, budget or "default"
  local depth=$1 budget=$2 memArg=()
  [ "$budget" != default ] && memArg=(--memory "$budget")
  local kb
  kb=$(peak_kb "$build/apps/svodag" build "$mesh" -o "$work/out.svdag" --depth "$depth" --threads "$threads" "${memArg[@]}" \
    --force --progress none)
  local report ratio=-
  report=$(sed -n 's/.*\(peak RSS [0-9]* MB of [0-9]* MB budget\).*/\1/p' "$work/out")
  [ "$budget" != default ] && ratio=$(awk -v kb="$kb" -v b="$(bytes "$budget")" 'BEGIN { printf "%.2f", kb * 1024 / b }')
  echo "| $budget | $depth | $threads | $(mb "$kb") MB | $report | $ratio |"
}
build_row 9 default
for depth in "${depths[@]}"; do
  for budget in "${budgets[@]}"; do build_row "$depth" "$budget"; done
done
