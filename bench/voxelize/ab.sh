#!/usr/bin/env bash
# Same-process A/B of the voxelizer against an older commit's: that commit's
# pipeline/voxelize.cpp, brick_map.cpp, exact_predicates.cpp and
# core/voxel_set.cpp (the voxelizer's whole hot path) are compiled into
# namespace svodag_old beside this tree's, with the build's flags, into one
# binary that voxelizes the same triangles on the same grid with each in
# turns; first it says which functions of each pair of objects have the same
# instructions.
#   bench/voxelize/ab.sh OLD_REV [BUILD_DIR] [-- voxelize_ab options: MESH... --depths --modes --rounds]
# BUILD_DIR (default build/) must hold this tree's svodag_formats and
# svodag_core (mesh reading and the grid fit, outside the timing). Without
# meshes it takes /work/shared/data/bunny00.off and armadillo.off.
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
old=$1 build=${2:-$top/build}
shift $(($# < 2 ? $# : 2)); [ "${1:-}" = "--" ] && shift
[ $# -gt 0 ] || set -- "$top/../shared/data/bunny00.off" "$top/../shared/data/armadillo.off"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir "$work/old"
git -C "$top" archive "$old" core formats pipeline | tar -x -C "$work/old"
flags=(-std=c++20 -O2 -fPIC)  # the build's (RelWithDebInfo is -O2 -g1; -g1 changes no instruction)
cgal=(-DBOOST_ALL_NO_LIB -DCGAL_USE_GMPXX=1 -frounding-math)  # as CGAL::CGAL gives svodag_exact
sources=(pipeline/voxelize.cpp pipeline/brick_map.cpp pipeline/exact_predicates.cpp core/voxel_set.cpp)
# From the colour merge on, the voxelizer also calls the colour sums: both sides get their own.
[ -f "$work/old/pipeline/voxel_colour.cpp" ] &&
  sources+=(pipeline/voxel_colour.cpp pipeline/texture.cpp formats/mesh/surface_colour.cpp)
objects=()
compile() {  # OUTPUT SOURCE FLAGS...
  local out=$work/$1 src=$2; shift 2
  c++ "${flags[@]}" "$@" -c "$src" -o "$out" & objects+=("$out")
}
for side in old new; do
  if [ $side = old ]; then tree=$work/old side_flags=(-Dsvodag=svodag_old -I"$work/old" -I"$top")
  else tree=$top side_flags=(-I"$top"); fi
  for src in "${sources[@]}"; do
    extra=(); [ "$src" = pipeline/exact_predicates.cpp ] && extra=("${cgal[@]}")
    compile "${side}_$(basename "$src" .cpp).o" "$tree/$src" "${side_flags[@]}" "${extra[@]}"
  done
  compile "ab_$side.o" "$top/bench/voxelize/ab/ab_$side.cpp" "${side_flags[@]}"
  wait
done
compile ab_main.o "$top/bench/voxelize/ab/ab_main.cpp" -I"$top"
wait
# An old side from before the colour merge has no colour sums of its own: the new side's
# come from these objects, or from the pipeline library (whose copies of the files above lose
# to these objects).
c++ "${objects[@]}" -o "$work/voxelize_ab" -L"$build/formats" -L"$build/core" -L"$build/pipeline" \
  -Wl,-rpath,"$build/formats:$build/core:$build/pipeline" -lsvodag_pipeline -lsvodag_formats -lsvodag_core -lgmpxx -lmpfr -lgmp -pthread
# The instructions first: a change that only moves code between files or
# reformats it should leave the compiled functions as they were.
for src in "${sources[@]}"; do
  name=$(basename "$src" .cpp)
  echo "$src: $(python3 "$top/bench/trace/ab/same_instructions.py" "$work/old_$name.o" "$work/new_$name.o" | head -1)"
  python3 "$top/bench/trace/ab/same_instructions.py" "$work/old_$name.o" "$work/new_$name.o" | tail -n +2
done
echo "load average before the runs: $(cut -d' ' -f1-3 /proc/loadavg) ($(nproc) cores)"
"$work/voxelize_ab" "$@"
echo "load average after the runs: $(cut -d' ' -f1-3 /proc/loadavg)"
