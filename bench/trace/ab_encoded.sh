#!/usr/bin/env bash
# Same-process A/B of the SVO encodings' tracers (render/trace.cpp) against
# an older commit's: that commit's trace.cpp, slab.cpp and core/dag.cpp are
# compiled into namespace svodag_old beside this tree's, with the same flags,
# into one binary that traces the same bytes and rays with each in turns;
# first it says which functions of the two trace.o have the same instructions.
#   bench/trace/ab_encoded.sh OLD_REV FILE.svdag [BUILD_DIR] [-- ab_encoded options]
# BUILD_DIR (default build/) must hold this tree's svodag_formats and svodag_core.
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
old=$1 file=$2 build=${3:-$top/build}
shift $(($# < 3 ? $# : 3)); [ "${1:-}" = "--" ] && shift
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir "$work/old"
git -C "$top" archive "$old" core formats render | tar -x -C "$work/old"
flags=(-std=c++20 -O2 -fPIC -DNDEBUG)
objects=()
compile() {  # OUTPUT SOURCE FLAGS...
  local out=$work/$1 src=$2; shift 2
  c++ "${flags[@]}" "$@" -c "$src" -o "$out" & objects+=("$out")
}
compile old_trace.o "$work/old/render/trace.cpp" -Dsvodag=svodag_old -I"$work/old"
compile old_slab.o "$work/old/render/slab.cpp" -Dsvodag=svodag_old -I"$work/old"
wait
compile old_dag.o "$work/old/core/dag.cpp" -Dsvodag=svodag_old -I"$work/old"
compile ab_old.o "$top/bench/trace/ab/ab_old.cpp" -Dsvodag=svodag_old -I"$work/old" -I"$top"
wait
compile new_trace.o "$top/render/trace.cpp" -I"$top"
compile new_slab.o "$top/render/slab.cpp" -I"$top"
wait
compile ab_new.o "$top/bench/trace/ab/ab_new.cpp" -I"$top"
compile ab_main.o "$top/bench/trace/ab/ab_main.cpp" -I"$top"
wait
c++ "${objects[@]}" -o "$work/ab_encoded" -L"$build/formats" -L"$build/core" -Wl,-rpath,"$build/formats:$build/core" \
  -lsvodag_formats -lsvodag_core -pthread
# The instructions first: a change that only moves where an offset is
# written should leave the walks' code as it was.
python3 "$top/bench/trace/ab/same_instructions.py" "$work/old_trace.o" "$work/new_trace.o"
"$work/ab_encoded" "$file" "$@"
