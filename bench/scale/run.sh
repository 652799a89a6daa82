#!/usr/bin/env bash
# How the out-of-core build scales -> docs/scaling.md and docs/scaling.png
#   bench/scale/run.sh [BUILD_DIR] [SCRATCH_DIR]
# Environment (defaults in brackets):
#   SIZES   triangle counts to subdivide the bunny to  [1000000 19000000 20000000]
#           (Loop subdivision multiplies by 4: 1.2 M, 19.3 M, 77.2 M triangles)
#   DEPTHS  depths for the fixed-mesh sweep             [12 13 14 15 16 17]
#   MEMORY  the --memory of the sweeps                  [512M]
# Every build runs under /usr/bin/time -v on 2 threads; the table keeps
# wall time, the build's own peak RSS report and time's maximum resident
# set, the work directory's size at its largest (bins + tiles + levels),
# voxels, SVO nodes, DAG nodes and file bytes.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
build=${1:-$top/build}
scratch=${2:-/tmp/svodag-scale}
sizes=(${SIZES:-1000000 19000000 20000000})
depths=(${DEPTHS:-12 13 14 15 16 17})
memory=${MEMORY:-512M}
svodag="$build/apps/svodag"
mkdir -p "$scratch"
results="$scratch/results.tsv"
: >"$results"

# One build: prints a TSV row (sweep, mesh, triangles, depth, memory, seconds,
# build peak, time -v peak, work bytes, voxels, svo, dag, file bytes).
run() {
  local sweep=$1 mesh=$2 depth=$3 mem=$4
  local out="$scratch/out.svdag" work="$scratch/work"
  rm -rf "$out" "$work"
  local memArg=()
  [ "$mem" != default ] && memArg=(--memory "$mem")
  /usr/bin/time -v "$svodag" build "$mesh" -o "$out" --depth "$depth" --threads 2 "${memArg[@]}" \
    --work "$work" --keep-work --progress json 2>"$scratch/err" >/dev/null || { cat "$scratch/err" >&2; exit 1; }
  local report maxrss workBytes
  report=$(grep '"event":"done"' "$scratch/err")
  maxrss=$(sed -n 's/.*Maximum resident set size (kbytes): \([0-9]*\).*/\1/p' "$scratch/err")
  workBytes=$(du -sb "$work" | cut -f1)
  /usr/bin/python3 - "$sweep" "$mesh" "$depth" "$mem" "$maxrss" "$workBytes" "$report" >>"$results" <<'PY'
import json, sys
sweep, mesh, depth, mem, maxrss, work, report = sys.argv[1:]
r = json.loads(report)
print("\t".join(str(x) for x in [sweep, mesh.split("/")[-1], r["triangles"], depth, mem, r["elapsed_s"], r["peak_rss_bytes"],
                                   int(maxrss) * 1024, work, r["voxels"], r["svo_nodes"], r["dag_nodes"], r["file_bytes"], r["tile_depth"], r["tiles"]]))
PY
  tail -1 "$results" >&2
  rm -rf "$out" "$work"
}

# The meshes: the bunny scan, Loop-subdivided (CGAL) and written as binary PLY.
meshes=()
for n in "${sizes[@]}"; do
  mesh="$scratch/bunny-$n.ply"
  [ -f "$mesh" ] || "$build/bench/scale/subdivide" "$top/data/bunny.ply" "$mesh" --min-triangles "$n" >&2
  meshes+=("$mesh")
done

# Triangles grow at depth 16.
run triangles "$top/data/bunny.ply" 16 "$memory"
for mesh in "${meshes[@]}"; do run triangles "$mesh" 16 "$memory"; done
# Depth grows on the bunny.
for d in "${depths[@]}"; do
  if [ "$d" = 16 ]; then  # the same build as the first of the triangle sweep
    awk -F'\t' -v OFS='\t' '$1 == "triangles" && $2 == "bunny.ply" { $1 = "depth"; print }' "$results" >>"$results.d16"
    cat "$results.d16" >>"$results" && rm -f "$results.d16"
    continue
  fi
  run depth "$top/data/bunny.ply" "$d" "$memory"
done
# The end-to-end goal: bunny at depth 12 and 13, default memory.
run bunny "$top/data/bunny.ply" 12 default
run bunny "$top/data/bunny.ply" 13 default

/usr/bin/python3 "$here/report.py" "$results" "$top/docs/scaling.png" >"$top/docs/scaling.md"
# The reading of the figures is written by hand for the run it describes.
cat "$here/notes.md" >>"$top/docs/scaling.md"
echo "wrote docs/scaling.md and docs/scaling.png" >&2
