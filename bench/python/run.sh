#!/usr/bin/env bash
# The figures of docs/python.md: the Python module against the same work in
# C++ on one machine in one run, on the bunny at 2^DEPTH (default 12), as a
# plain file and as a compact one.
#   bench/python/run.sh [BUILD_DIR] [DEPTH] [THREADS]
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
build=$(cd "${1:-$root/build}" && pwd)
depth=${2:-12}
threads=${3:-$(nproc)}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$build/apps/svodag" build "$root/data/bunny.ply" -o "$work/bunny.svdag" --depth "$depth" --progress none
echo "bunny at depth $depth, $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo "| work | size | Python (svodag) | C++ (library) |"
echo "|---|---|---:|---:|"
PYTHONPATH="$build/python" /usr/bin/python3 "$root/bench/python/bench.py" "$work/bunny.svdag" \
  "$build/python/svodag_python_reference" "$threads"
# The same voxels as a compact file (48 transforms), read and traced in place.
"$build/apps/svodag" convert "$work/bunny.svdag" -o "$work/compact.svdag" --encoding compact
PYTHONPATH="$build/python" /usr/bin/python3 "$root/bench/python/bench.py" "$work/compact.svdag" \
  "$build/python/svodag_python_reference" "$threads" ", compact"
