#!/usr/bin/env bash
# Voxelization throughput against OpenVDB on the real scans -> docs/voxelize.md
#   bench/voxelize/run.sh [BUILD_DIR]
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$top/build}
scans=("$top/data/bunny.ply")
[ -f "$top/../shared/data/armadillo.off" ] && scans+=("$top/../shared/data/armadillo.off")
{
  echo "# Voxelization throughput"
  echo
  echo "Made by \`bench/voxelize/run.sh\` (commit $(git -C "$top" rev-parse --short HEAD), $(nproc) cores): conservative"
  echo "(26-separating) surface voxelization, best of 3 runs, against OpenVDB's \`tools::meshToUnsignedDistanceField\`"
  echo "with a narrow band of one voxel on the same mesh and grid, in the same run. Voxelization only: no file"
  echo "reading, octree or writing. OpenVDB runs on TBB with every core, in a child process capped at 16 GiB of"
  echo "address space (at 8192³ it needs more than the machine's 24 GiB and was killed by the kernel without the cap)."
  echo
  echo "Goal (issue 3): at least 100 M voxels/s on 2 threads and at least 20× OpenVDB's time."
  echo
  "$build/bench/voxelize_bench" "${scans[@]}" --depths 12,13 --repeat 3
  cat "$top/bench/voxelize/notes.md"
  echo
  echo "## Hard shapes: faces on grid planes, slivers"
  echo
  echo "Made by \`build/bench/voxelize_bench --cubes 9,10,11,12 --slivers 12,13,14,15,16,17,18 --repeat 3\` (commit"
  echo "$(git -C "$top" rev-parse --short HEAD), $(nproc) cores)."
  echo
  "$build/bench/voxelize_bench" --cubes 9,10,11,12 --slivers 12,13,14,15,16,17,18 --repeat 3
  cat "$top/bench/voxelize/hard_shapes.md"
  echo
  echo "## The diagonal sliver in every mode"
  echo
  echo "Made by \`build/bench/voxelize_bench --sliver-modes 12,13,14,15,16,17,18 --repeat 3\` (commit"
  echo "$(git -C "$top" rev-parse --short HEAD), $(nproc) cores)."
  echo
  "$build/bench/voxelize_bench" --sliver-modes 12,13,14,15,16,17,18 --repeat 3
  cat "$top/bench/voxelize/sliver_modes.md"
  echo
  cat "$top/bench/voxelize/ab.md"  # measured by bench/voxelize/ab.sh, not rerun here
} >"$top/docs/voxelize.md"
cat "$top/docs/voxelize.md"
