#!/usr/bin/env bash
# What accuracy costs in time -> docs/accuracy.md and docs/accuracy.png
#   bench/accuracy/run.sh [BUILD_DIR] [DEPTHS]     (default: build 8,9,10,11,12,13)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
build=${1:-$top/build}
depths=${2:-8,9,10,11,12,13}
scans=("$top/data/bunny.ply")
[ -f "$top/../shared/data/armadillo.off" ] && scans+=("$top/../shared/data/armadillo.off")
results=$(mktemp)
trap 'rm -f "$results"' EXIT
"$build/bench/accuracy_bench" "${scans[@]}" --depths "$depths" --threads 2 | tee "$results"
/usr/bin/python3 "$here/report.py" "$results" "$depths" "$top/docs/accuracy.png" >"$top/docs/accuracy.md"
echo "wrote docs/accuracy.md and docs/accuracy.png" >&2
