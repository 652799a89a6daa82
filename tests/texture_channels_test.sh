#!/usr/bin/env bash
# An image of many channels (a layered EXR, a TIFF of 64) as a map_Kd: the
# texture reader reads only the channels a texture uses (R, G, B or the
# grey), so a build under --memory 256M stays within 1.1 x of it. It read
# every channel as floats: 4 bytes a channel a texel beyond what the texture
# is charged (1024 x 1024 x 64 channels: 459 MB peak; the 3 channels: 156 MB).
#   tests/texture_channels_test.sh SVODAG
set -euo pipefail
svodag=$1
source "$(dirname "$0")/test_lib.sh"
# peak_kb, within_bar
source "$(dirname "$0")/memory_bar_lib.sh"
command -v oiiotool >/dev/null || fail "oiiotool (openimageio-tools, deploy/install-deps.sh) is missing"
oiiotool --pattern constant:color=0.5 1024x1024 64 -d uint8 --compression zip -o "$work/many.tif"
printf 'newmtl a\nmap_Kd many.tif\n' >"$work/m.mtl"
printf 'mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0.5\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nusemtl a\nf 1/1 2/2 3/3\nf 2/2 4/4 3/3\n' >"$work/m.obj"
kb=$(peak_kb "$work" "$svodag" build "$work/m.obj" -o "$work/m.svdag" --depth 5 --threads 1 \
  --progress none --memory 256M)
within_bar "$kb" 256 "a build of a 64-channel texture"
echo "texture_channels_test: ok ($kb kB)"
