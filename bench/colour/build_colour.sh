#!/usr/bin/env bash
# Wall and CPU (user) seconds and peak RSS of `svodag build` with and
# without colour, the head scan's PLY (vertex colours) and OBJ (1024^2
# texture), on one thread (docs/colour.md, "The build with colour: figures").
#   bench/colour/build_colour.sh [SVODAG] [DATA_DIR]
# SVODAG_DEPTHS (default "10 11 12 13") picks the depths, SVODAG_MEMORY
# (default 1G) the --memory. SVODAG_BASE, a second command (split on
# spaces, e.g. "env LD_LIBRARY_PATH=DIR DIR/svodag"), runs after each run
# of SVODAG on the same row: the two interleaved on a shared machine.
set -euo pipefail
svodag=${1:-build/apps/svodag}
data=${2:-$(dirname "$0")/../../data/colour/lee-perry-smith}
depths=${SVODAG_DEPTHS:-10 11 12 13}
memory=${SVODAG_MEMORY:-1G}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
base=${SVODAG_BASE:-}
printf 'binary\tmesh\tdepth\tcolour\twall_s\tuser_s\tpeak_rss_mib\n'
for mesh in LeePerrySmith.ply LeePerrySmith.obj; do
  for depth in $depths; do
    for colour in off on; do
      flag=()
      [ $colour = off ] && flag=(--no-colour)
      for which in svodag ${base:+base}; do
        command=("$svodag")
        [ $which = base ] && read -r -a command <<<"$base"
        rm -rf "$dir/o.svdag" "$dir/o.svdag.work"
        /usr/bin/time -f "%e %U %M" -o "$dir/time" "${command[@]}" build "$data/$mesh" \
          --depth $depth --threads 1 --memory "$memory" "${flag[@]}" -o "$dir/o.svdag" \
          2>"$dir/err" >/dev/null || { cat "$dir/err" >&2; exit 1; }
        read -r wall user kib < <(tail -1 "$dir/time")
        printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' $which "$mesh" $depth $colour "$wall" "$user" \
          $((kib / 1024))
      done
    done
  done
done
