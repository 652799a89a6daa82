#!/usr/bin/env bash
# The texture reader is found in an install laid out as bin/ and lib/ (the
# container image: deploy/docker/Dockerfile copies svodag to bin/, the
# module and its process to lib/): a textured build there failed "cannot
# load the texture reader", since it was looked for beside svodag only.
#   tests/texture_install_test.sh SVODAG
set -euo pipefail
svodag=$1
source "$(dirname "$0")/test_lib.sh"
apps=$(dirname "$svodag")
mkdir -p "$work/prefix/bin" "$work/prefix/lib"
cp "$svodag" "$work/prefix/bin/"
cp "$apps/libsvodag_texture_reader.so" "$apps/svodag-texture-reader" "$work/prefix/lib/"
oiiotool --pattern constant:color=1,0,0 4x4 3 -d uint8 -o "$work/red.png"
printf 'newmtl a\nmap_Kd red.png\n' >"$work/m.mtl"
printf 'mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl a\nf 1/1 2/2 3/3\n' >"$work/m.obj"
"$work/prefix/bin/svodag" build "$work/m.obj" -o "$work/m.svdag" --depth 5 --progress none \
  2>"$work/err" || fail "a textured build from bin/ with the reader in lib/: $(cat "$work/err")"
"$svodag" info "$work/m.svdag" | grep -qi 'colour' || fail "the DAG has no colour: $("$svodag" info "$work/m.svdag")"
# Beside svodag, where the build tree has it, it is still the one taken first.
rm "$work/prefix/lib/libsvodag_texture_reader.so"
! "$work/prefix/bin/svodag" build "$work/m.obj" -o "$work/n.svdag" --depth 5 --progress none \
  2>"$work/err" || fail "built without a reader"
grep -q "prefix/bin/libsvodag_texture_reader.so: cannot load the texture reader" "$work/err" ||
  fail "the error does not name where the reader was looked for: $(cat "$work/err")"
echo "$test_name: ok"
