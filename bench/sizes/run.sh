#!/usr/bin/env bash
# The seed's size comparison on the real scans: builds each at several depths
# and writes docs/sizes.md from `svodag stats --json`.
#   bench/sizes/run.sh [BUILD_DIR] [DEPTHS...]      (default: build 10 12 14)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
build=${1:-$top/build}
shift || true
depths=("$@")
[ ${#depths[@]} -gt 0 ] || depths=(10 12 14)
svodag="$build/apps/svodag"
[ -x "$svodag" ] || { echo "run.sh: $svodag is missing; build first" >&2; exit 1; }

scans=("$top/data/bunny.ply")
[ -f "$top/../shared/data/armadillo.off" ] && scans+=("$top/../shared/data/armadillo.off")

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
results="$work/results.jsonl"
for scan in "${scans[@]}"; do
  name=$(basename "${scan%.*}")
  for depth in "${depths[@]}"; do
    out="$work/$name-$depth.svdag"
    start=$(date +%s%N)
    /usr/bin/time -f "%M" -o "$work/rss" "$svodag" build "$scan" -o "$out" --depth "$depth" 2>"$work/build.log"
    seconds=$(( ($(date +%s%N) - start) / 1000000 ))e-3
    "$svodag" verify "$out" >/dev/null
    "$svodag" stats "$out" --json >"$work/stats.json"
    python3 - "$name" "$depth" "$seconds" "$(cat "$work/rss")" "$work/stats.json" >>"$results" <<'PY'
import json, sys
name, depth, seconds, rss_kb, path = sys.argv[1:]
stats = json.load(open(path))
stats.update(scan=name, build_seconds=float(seconds), build_peak_rss_kb=int(rss_kb))
print(json.dumps(stats))
PY
    echo "$name depth $depth: $(tail -n1 "$work/build.log")" >&2
  done
done
python3 "$here/report.py" "$results" "${depths[*]}" >"$top/docs/sizes.md"
echo "wrote $top/docs/sizes.md" >&2
