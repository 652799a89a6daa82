#!/usr/bin/env bash
# The memory bar of a large glTF (issue 19, docs/memory.md "A large glTF"):
# a .glb whose BIN chunk is twice the reader's share of --memory builds
# within 1.1 times --memory, its buffers mapped rather than copied.
#   tests/gltf_memory_test.sh SVODAG_BINARY MAKE_SPHERE_GLB
set -euo pipefail
svodag=$1
make_sphere=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "gltf_memory_test: FAIL: $*" >&2; exit 1; }

# 1.9 M triangles, 35 MB of buffers: read into a string and copied by
# tinygltf, they peaked at 105 MiB (main at c18c2e0); mapped, 39 MiB.
python3 "$make_sphere" 980 "$work/sphere.glb"
/usr/bin/time -f "%M" -o "$work/rss" "$svodag" build "$work/sphere.glb" -o "$work/sphere.svdag" \
  --depth 8 --threads 1 --memory 64M --progress none >"$work/out" 2>&1 ||
  fail "the build with --memory 64M failed: $(cat "$work/out")"
kb=$(cat "$work/rss")
[ "$kb" -le $((64 * 1024 * 11 / 10)) ] ||
  fail "the .glb build with --memory 64M peaked at $kb kB (bar: 1.1 x 64 MiB)"
"$svodag" verify "$work/sphere.svdag" >/dev/null || fail "verify of the .glb's file"
echo "gltf_memory_test: ok ($kb kB)"
