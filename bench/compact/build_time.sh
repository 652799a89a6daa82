#!/usr/bin/env bash
# Build time and peak RSS of `svodag build` with plain and with compact
# levels (--encoding compact, 48 transforms), on the same meshes and grids,
# in turns in one run: CPU seconds (user + system), wall seconds, peak RSS
# and bytes, and compact / plain. Prints a markdown table (docs/compact.md).
#   bench/compact/build_time.sh [BUILD_DIR] [DEPTHS...]      (default: build 12 14)
# MESHES="A B" replaces the meshes (default: data/bunny.ply and
# ../shared/data/armadillo.off); ROUNDS=N builds each N times in turns and
# keeps each encoding's least CPU time (default 1).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
build=${1:-$top/build}
depths=("${@:2}")
[ ${#depths[@]} -gt 0 ] || depths=(12 14)
svodag="$build/apps/svodag"
[ -x "$svodag" ] || { echo "build_time.sh: $svodag is missing; build first (ninja svodag)" >&2; exit 1; }
read -r -a meshes <<<"${MESHES:-$top/data/bunny.ply $top/../shared/data/armadillo.off}"
rounds=${ROUNDS:-1}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

echo "| mesh | grid | encoding | CPU s | wall s | peak RSS MB | bytes | CPU ÷ plain | wall ÷ plain |"
echo "|---|---|---|---:|---:|---:|---:|---:|---:|"
for mesh in "${meshes[@]}"; do
  name=$(basename "${mesh%.*}")
  for depth in "${depths[@]}"; do
    declare -A cpu=() wall=() rss=() bytes=()
    for ((round = 0; round < rounds; round++)); do
      for encoding in plain compact; do
        out="$work/$name-$depth-$encoding.svdag"
        rm -f "$out"
        /usr/bin/time -f "%U %S %e %M" -o "$work/time" "$svodag" build "$mesh" -o "$out" \
          --depth "$depth" --encoding "$encoding" --progress none 2>"$work/log" ||
          { cat "$work/log" >&2; exit 1; }
        read -r user sys elapsed kb <"$work/time"
        c=$(python3 -c "print(f'{$user + $sys:.2f}')")
        if [ -z "${cpu[$encoding]:-}" ] || python3 -c "import sys; sys.exit(not $c < ${cpu[$encoding]})"; then
          cpu[$encoding]=$c wall[$encoding]=$elapsed rss[$encoding]=$((kb / 1024))
        fi
        bytes[$encoding]=$(stat -c %s "$out")
        rm -f "$out"
      done
    done
    for encoding in plain compact; do
      ratio=$(python3 -c "print(f'{${cpu[$encoding]} / ${cpu[plain]}:.2f}')")
      wratio=$(python3 -c "print(f'{${wall[$encoding]} / ${wall[plain]}:.2f}')")
      echo "| $name | $((1 << depth))³ | $encoding | ${cpu[$encoding]} | ${wall[$encoding]} | ${rss[$encoding]} | ${bytes[$encoding]} | $ratio | $wratio |"
    done
    unset cpu wall rss bytes
  done
done
