#!/usr/bin/env bash
# The memory bar of a large glTF (issue 19, docs/memory.md "A large glTF"):
# a .glb whose BIN chunk is twice the reader's share of --memory builds
# within 1.1 times --memory, its buffers mapped rather than copied.
#   tests/gltf_memory_test.sh SVODAG_BINARY MAKE_SPHERE_GLB
set -euo pipefail
svodag=$1
make_sphere=$2
source "$(dirname "$0")/test_lib.sh"
. "$(dirname "$0")/memory_bar_lib.sh"

# 1.9 M triangles, 35 MB of buffers: read into a string and copied by
# tinygltf, they peaked at 105 MiB (main at c18c2e0); mapped, 39 MiB.
python3 "$make_sphere" 980 "$work/sphere.glb"
kb=$(peak_kb "$work" "$svodag" build "$work/sphere.glb" -o "$work/sphere.svdag" \
  --depth 8 --threads 1 --memory 64M --progress none)
within_bar "$kb" 64 "the .glb build with --memory 64M"
"$svodag" verify "$work/sphere.svdag" >/dev/null || fail "verify of the .glb's file"
echo "gltf_memory_test: ok ($kb kB)"
