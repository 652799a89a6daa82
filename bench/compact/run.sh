#!/usr/bin/env bash
# Sizes of the compact encoding against SymVox (Villanueva et al.'s SSVDAG)
# on the same meshes and grids, in one run: builds each mesh with svodag and
# with SymVox's svbuilder, converts the .svdag to the compact encoding under
# both groups (compact_bench checks the way back) and prints a table.
#   SYMVOX=/path/to/svbuilder bench/compact/run.sh [BUILD_DIR] [DEPTHS...]
# (default: build 12 14). SymVox is built outside the repo (docs/compact.md);
# without SYMVOX its columns are left empty. Meshes: ../shared/data/*.off.
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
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
meshes=("$data/bunny00.off" "$data/armadillo.off")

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

python3 - "$results" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def bpv(b, v): return f"{8 * b / v:.3f}" if b and v else "-"
def mb(b): return f"{b:,}" if b else "-"
print("| mesh | grid | voxels (svodag / SymVox) | encoding | bytes | bits/voxel | / SymVox SSVDAG |")
print("|---|---|---|---|---:|---:|---:|")
for r in rows:
    v, ss = r["voxels"], r["symvox_ssvdag"]
    grid = f"{2 ** r['depth']}³"
    vox = f"{v:,} / {r['symvox_voxels']:,}" if r["symvox_voxels"] else f"{v:,}"
    for label, b, vv in [("svodag .svdag (plain)", r["svdag_bytes"], v),
                         ("SymVox SVDAG", r["symvox_svdag"], r["symvox_voxels"]),
                         ("SymVox SSVDAG", ss, r["symvox_voxels"]),
                         ("compact, 8 reflections", r["compact_reflections"]["bytes"], v),
                         ("compact, 48 transforms", r["compact_full"]["bytes"], v)]:
        ratio = f"{b / ss:.3f}" if b and ss else "-"
        print(f"| {r['mesh']} | {grid} | {vox} | {label} | {mb(b)} | {bpv(b, vv)} | {ratio} |")
print()
print()
print("CPU seconds (user + system; the conversions are one thread), peak RSS in MB.")
print()
print("| mesh | grid | DAG nodes | nodes, 8 reflections | nodes, 48 | svodag build CPU s / peak MB | plain -> compact CPU s (8 / 48) | compact -> plain CPU s (8 / 48) | validate CPU s (8 / 48) | bench peak MB | SymVox CPU s / peak MB |")
print("|---|---|---:|---:|---:|---|---|---|---|---:|---|")
for r in rows:
    c8, c48 = r["compact_reflections"], r["compact_full"]
    conv = lambda k: f"{c8[k]:.2f} / {c48[k]:.2f}"
    to = f"{c8['reduce_seconds'] + c8['encode_seconds']:.2f} / {c48['reduce_seconds'] + c48['encode_seconds']:.2f}"
    sv = f"{r['symvox_ms'] / 1000:.1f} / {r['symvox_rss_kb'] // 1024}" if r["symvox_ms"] else "-"
    print(f"| {r['mesh']} | {2 ** r['depth']}³ | {r['dag_nodes']:,} | {c8['nodes']:,} | {c48['nodes']:,} | "
          f"{r['build_ms'] / 1000:.1f} / {r['build_rss_kb'] // 1024} | {to} | {conv('expand_seconds')} | {conv('validate_seconds')} | "
          f"{r['bench_rss_kb'] // 1024} | {sv} |")
PY
