#!/usr/bin/env bash
# The cost of looking at the interrupter before each read of the texture
# reader's answer (readFromChild's whileWaiting): a two-triangle OBJ whose
# texture is SIZE x SIZE (its answer SIZE^2 x 12 bytes), built at depth 6,
# RUNS times with each svodag in turn; prints each build's wall seconds.
#   bench/attack/kill/answer_time.sh SIZE RUNS SVODAG...
set -euo pipefail
size=$1 runs=$2
shift 2
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cd "$dir"
oiiotool --pattern noise:type=uniform:min=0:max=1 "${size}x${size}" 3 -d uint8 -o t.png
printf 'newmtl a\nmap_Kd t.png\n' >m.mtl
printf 'mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 1\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nusemtl a\nf 1/1 2/2 3/3\nf 2/2 4/4 3/3\n' >m.obj
for run in $(seq 1 "$runs"); do
  for svodag in "$@"; do
    rm -rf w o.svdag
    start=$(date +%s.%N)
    "$svodag" build m.obj --depth 6 --threads 2 --progress none -o o.svdag --work w 2>/dev/null
    echo "$run $svodag $(echo "$(date +%s.%N) - $start" | bc)"
  done
done
