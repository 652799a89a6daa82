#!/usr/bin/env bash
# Two svodag binaries' builds with and without colour, interleaved (each
# row: A then B), the head scan's PLY and OBJ on one thread with --memory
# 1G: user seconds and peak RSS per run (docs/colour.md, "After colourcells").
#   bench/colour/build_colour_ab.sh SVODAG_A SVODAG_B [REPS] [DEPTHS] [DATA_DIR]
# A binary may be a wrapper script (one of another build with its libraries).
set -euo pipefail
a=$1
b=$2
reps=${3:-2}
depths=${4:-12 13}
data=${5:-$(dirname "$0")/../../data/colour/lee-perry-smith}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
printf 'rep\tmesh\tdepth\tcolour\tbinary\tuser_s\tpeak_rss_mib\tload\n'
for rep in $(seq "$reps"); do
  for depth in $depths; do
    for mesh in LeePerrySmith.ply LeePerrySmith.obj; do
      for colour in off on; do
        for svodag in "$a" "$b"; do
          flag=()
          [ $colour = off ] && flag=(--no-colour)
          rm -rf "$dir/o.svdag" "$dir/o.svdag.work"
          /usr/bin/time -f "%U %M" -o "$dir/time" "$svodag" build "$data/$mesh" --depth "$depth" \
            --threads 1 --memory 1G "${flag[@]}" -o "$dir/o.svdag" 2>"$dir/err" >/dev/null ||
            { cat "$dir/err" >&2; exit 1; }
          read -r user kib < <(tail -1 "$dir/time")
          printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$rep" "$mesh" "$depth" $colour "$svodag" "$user" \
            $((kib / 1024)) "$(cut -d' ' -f1 /proc/loadavg)"
        done
      done
    done
  done
done
