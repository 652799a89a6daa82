#!/usr/bin/env bash
# Ray tracing speed of the DAG, the SVO encodings, OpenVDB and Embree on the
# real scans -> docs/tracing.md and the pictures in docs/tracing/
#   bench/trace/run.sh [BUILD_DIR] [DEPTHS]
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$top/build}
depths=${2:-12,14,16}
scans=("$top/data/bunny.ply")
[ -f "$top/../shared/data/armadillo.off" ] && scans+=("$top/../shared/data/armadillo.off")
cache=${TRACE_BENCH_CACHE:-/tmp/svodag-trace-bench}
{
  echo "# Ray tracing"
  echo
  echo "Made by \`bench/trace/run.sh\` (commit $(git -C "$top" rev-parse --short HEAD), $(nproc) cores,"
  echo "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')). Every structure traces the same"
  echo "voxels (conservative surface voxelization of each scan) with the same camera: framed to fit, 35° azimuth,"
  echo "20° elevation, 30° field of view, 1024×1024, 2 threads, the first table's three frames in turns, best of 5 (with AO, of 3); the effect costs best of 3 frames (with AO, 1); against the peers best of 9 rounds, the DAG and the peers in turns. OpenVDB traces the same voxels"
  echo "(a BoolGrid, \`tools::VolumeRayIntersector\` then \`math::DDA\` inside each interval); Embree 3 traces the"
  echo "original triangles (\`rtcIntersect1\`, \`rtcOccluded1\`). The SVO encodings are expanded from the DAG (no voxels"
  echo "decoded) and traced where each fits in memory beside the tree it is encoded from; OpenVDB up to depth 14: it needs"
  echo "the voxels decoded, which at 65536³ does not fit in this machine's memory."
  echo
  echo "Goals (issue 6): the DAG at least 3× faster than OpenVDB's intersector and within 2× of Embree on primary rays."
  echo
  "$build/bench/trace_bench" "${scans[@]}" --depths "$depths" --cache "$cache" --pictures "$top/docs/tracing"
  cat "$top/bench/trace/notes.md"
} >"$top/docs/tracing.md"
cat "$top/docs/tracing.md"
