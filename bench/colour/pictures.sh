#!/usr/bin/env bash
# The head scan's textured OBJ at depth 10, one picture per --colour-error
# (0, 1, 2, 4, 8), and beside them the same mesh at depth 12 (lossless,
# voxels a quarter as wide) standing in for the textured mesh: the same
# camera (on the face, in the mesh's units), light and size
# (docs/colour.md, "Pictures per error bound"). Prints each file's colour
# bits per voxel and its error against the lossless file.
#   bench/colour/pictures.sh [SVODAG] [DATA_DIR] [OUT_DIR]
set -euo pipefail
svodag=${1:-build/apps/svodag}
data=${2:-$(dirname "$0")/../../data/colour/lee-perry-smith}
out=${3:-$(dirname "$0")/../../docs/colour}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$out"
mesh=$data/LeePerrySmith.obj
build() {  # DEPTH ERROR OUTPUT
  "$svodag" build "$mesh" --depth "$1" --colour-error "$2" --threads 2 --memory 1G \
    --progress none -o "$3" 2>/dev/null
}
render() {  # SVDAG PNG
  printf '{"dag": "%s", "camera": {"position": [0, 1.4, 14], "target": [0, 1.4, 0],
 "up": [0, 1, 0], "fov": 19}, "width": 256, "height": 256, "samples": 4}\n' "$1" >"$dir/scene.json"
  "$svodag" render "$dir/scene.json" -o "$2" >/dev/null 2>&1
}
printf 'picture\tcolour_bits_per_voxel\tmax_error\tpsnr_db\n'
for e in 0 1 2 4 8; do
  build 10 $e "$dir/head-e$e.svdag"
  render "$dir/head-e$e.svdag" "$out/head-10-e$e.png"
  "$svodag" stats --json --colour-reference "$dir/head-e0.svdag" "$dir/head-e$e.svdag" |
    python3 -c 'import json, sys; c = json.load(sys.stdin)["colour"]
print("%s\t%.2f\t%s\t%s" % (sys.argv[1], c["bits_per_voxel"], c["max_error"], c["psnr_db"]))' "head-10-e$e.png"
done
build 12 0 "$dir/head-12.svdag"
render "$dir/head-12.svdag" "$out/head-12-reference.png"
ls -l "$out"/head-*.png >&2
