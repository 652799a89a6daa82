#!/usr/bin/env bash
# The memory bar of issue 22 (docs/python.md): open the bunny at 65536^3
# (depth 16, about 1.5 GB) and read level 8; the peak RSS of the Python
# process must stay under 100 MB. Too slow to build in the test suite
# (python/tests/test_read.py checks the same on a depth-11 file by the
# mapping's resident bytes).
#   bench/python/rss.sh [BUILD_DIR] [SVDAG]   (SVDAG: an existing depth-16 file; else it is built)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
build=$(cd "${1:-$root/build}" && pwd)
file=${2:-}
if [ -z "$file" ]; then
  file=$root/build/bunny-16.svdag
  [ -f "$file" ] || "$build/apps/svodag" build "$root/data/bunny.ply" -o "$file" --depth 16 --progress human
fi
PYTHONPATH="$build/python" /usr/bin/python3 - "$file" <<'PY'
import resource, sys, time, svodag
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
dag = svodag.open(sys.argv[1])
cells = dag.voxels(8)
seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(f"{sys.argv[1]}: {dag.file_bytes / 1e9:.2f} GB, depth {dag.depth}; level 8: {len(cells)} cells "
      f"in {seconds:.3f} s; peak RSS {peak / 1024:.1f} MB (after imports {before / 1024:.1f} MB)")
sys.exit(0 if peak < 100 * 1024 else 1)
PY
