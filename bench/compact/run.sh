#!/usr/bin/env bash
# Sizes of the compact encoding against SymVox (Villanueva et al.'s SSVDAG)
# on the same meshes and grids, in one run: builds each mesh with svodag and
# with SymVox's svbuilder, converts the .svdag to the compact encoding under
# both groups (compact_bench checks the way back) and prints a table.
#   SYMVOX=/path/to/svbuilder bench/compact/run.sh [BUILD_DIR] [DEPTHS...]
# (default: build 12 14). SymVox is built outside the repo (docs/compact.md);
# without SYMVOX its columns are left empty. Meshes: ../shared/data/*.off.
# MESHES="A.off B.off" replaces the two meshes; RESULTS_COPY=FILE keeps the raw rows (report.py makes the tables from them).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
build=${1:-$top/build}
depths=("${@:2}")
[ ${#depths[@]} -gt 0 ] || depths=(12 14)
svodag="$build/apps/svodag"
bench="$build/bench/compact_bench"
for tool in "$svodag" "$bench"; do
  [ -x "$tool" ] || { echo "run.sh: $tool is missing; build first (ninja svodag compact_bench)" >&2; exit 1; }
done
symvox=${SYMVOX:-}
[ -z "$symvox" ] || [ -x "$symvox" ] || { echo "run.sh: SYMVOX=$symvox is not an executable" >&2; exit 1; }
data=${DATA:-$top/../shared/data}
read -r -a meshes <<<"${MESHES:-$data/bunny00.off $data/armadillo.off}"

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
results="$work/results.jsonl"
for mesh in "${meshes[@]}"; do
  name=$(basename "${mesh%.*}")
  # SymVox reads ASCII OBJ only: the same vertices and triangles.
  awk 'NR == 1 { next } NR == 2 { nv = $1; next } nv > 0 && NF >= 3 { print "v", $1, $2, $3; nv--; next }
       NF >= 4 && $1 == 3 { print "f", $2 + 1, $3 + 1, $4 + 1 }' "$mesh" >"$work/$name.obj"
  for depth in "${depths[@]}"; do
    out="$work/$name-$depth.svdag"
    /usr/bin/time -f "%M %U %S" -o "$work/rss" "$svodag" build "$mesh" -o "$out" --depth "$depth" 2>"$work/build.log"
    read -r build_rss user sys <"$work/rss"
    build_ms=$(python3 -c "print(round(1000 * ($user + $sys)))")
    /usr/bin/time -f "%M" -o "$work/rss" "$bench" "$out" >"$work/compact.json"
    bench_rss=$(cat "$work/rss")
    rm -f "$out"
    sv_svdag=0 sv_ssvdag=0 sv_voxels=0 sv_ms=0 sv_rss=0
    if [ -n "$symvox" ]; then
      steps=$(( depth >= 13 ? 3 : 2 ))
      (cd "$work" && /usr/bin/time -f "%M %U %S" -o "$work/rss" "$symvox" "$name.obj" "$depth" "$steps" \
        "$name-$depth-symvox.svdag" "$name-$depth.ssvdag" >"$work/symvox.log" 2>&1)
      read -r sv_rss user sys <"$work/rss"
      sv_ms=$(python3 -c "print(round(1000 * ($user + $sys)))")
      sv_svdag=$(stat -c %s "$work/$name-$depth-symvox.svdag")
      sv_ssvdag=$(stat -c %s "$work/$name-$depth.ssvdag")
      sv_voxels=$(sed -n 's/^Voxels:.*(\([0-9]*\))$/\1/p' "$work/symvox.log")
      rm -f "$work/$name-$depth-symvox.svdag" "$work/$name-$depth.ssvdag"
    fi
    python3 - "$name" "$depth" "$work/compact.json" "$build_ms" "$build_rss" "$bench_rss" \
      "$sv_svdag" "$sv_ssvdag" "$sv_voxels" "$sv_ms" "$sv_rss" >>"$results" <<'PY'
import json, sys
name, depth, path = sys.argv[1:4]
r = json.load(open(path))
keys = ["build_ms", "build_rss_kb", "bench_rss_kb", "symvox_svdag", "symvox_ssvdag", "symvox_voxels", "symvox_ms", "symvox_rss_kb"]
r.update(mesh=name, **{k: int(v or 0) for k, v in zip(keys, sys.argv[4:])})
print(json.dumps(r))
PY
    echo "$name depth $depth done" >&2
  done
done

python3 "$here/report.py" "$results"
[ -z "${RESULTS_COPY:-}" ] || cp "$results" "$RESULTS_COPY"  # the raw rows, to keep
