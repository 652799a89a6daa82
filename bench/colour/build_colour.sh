#!/usr/bin/env bash
# Wall time and peak RSS of `svodag build` with and without colour, the
# head scan's PLY (vertex colours) and OBJ (1024^2 texture) at depths
# 10-12 (docs/colour.md, "The build with colour: figures").
#   bench/colour/build_colour.sh [SVODAG] [DATA_DIR]
# Until the writer writes colour, a coloured build stops at the writer:
# its time is that of every stage but the file's.
set -euo pipefail
svodag=${1:-build/apps/svodag}
data=${2:-$(dirname "$0")/../../data/colour/lee-perry-smith}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
printf 'mesh\tdepth\tcolour\tseconds\tpeak_rss_mib\n'
for mesh in LeePerrySmith.ply LeePerrySmith.obj; do
  for depth in 10 11 12; do
    for colour in on off; do
      flag=()
      [ $colour = off ] && flag=(--no-colour)
      rm -rf "$dir/o.svdag" "$dir/o.svdag.work"
      /usr/bin/time -f "%e %M" -o "$dir/time" "$svodag" build "$data/$mesh" --depth $depth \
        --threads 2 --memory 1G "${flag[@]}" -o "$dir/o.svdag" 2>"$dir/err" ||
        grep -q "colour attributes are not written yet" "$dir/err" || { cat "$dir/err" >&2; exit 1; }
      read -r seconds kib < <(tail -1 "$dir/time")
      printf '%s\t%s\t%s\t%s\t%s\n' "$mesh" $depth $colour "$seconds" $((kib / 1024))
    done
  done
done
