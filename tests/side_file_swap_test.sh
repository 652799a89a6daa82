#!/usr/bin/env bash
# A texture swapped between the readers' check of side files and the tiles'
# read of it (docs/robustness.md): the build is held after its partition
# (SVODAG_CRASH_AT=partition-done:1:stop: the mesh and its MTL are read, the
# texture not yet), the texture replaced, the build let go. The tiles open
# the texture themselves and check what they opened: a symlink to a file
# outside --side-files-under (of the very same bytes, so no checksum tells;
# it was read) is refused, naming the texture and its MTL line, and so is a
# FIFO (it was waited on forever). As it was, the texture builds.
#   tests/side_file_swap_test.sh SVODAG_BINARY DATA_DIR (data/colour/lee-perry-smith)
set -euo pipefail
svodag=$1
data=$2
source "$(dirname "$0")/test_lib.sh"
dir=$work
mkdir "$dir/in"
cp "$data/LeePerrySmith.obj" "$data/LeePerrySmith.mtl" "$data/Map-COL.jpg" "$dir/in/"
cp "$data/Map-COL.jpg" "$dir/secret.jpg"  # outside the folder of side files
cp "$data/Map-COL.jpg" "$dir/texture.orig"
build=("$svodag" build "$dir/in/LeePerrySmith.obj" --depth 6 --tile-depth 4 --threads 2
  --memory 128M --progress none --side-files-under "$dir/in")

# held NAME SWAP...: the build held after its partition, SWAP run, the build let
# go; its exit status in $code, its errors in $dir/NAME.err.
held() {
  local name=$1
  shift
  rm -rf "$dir/$name.work" "$dir/$name.svdag"
  (exec env SVODAG_CRASH_AT=partition-done:1:stop "${build[@]}" -o "$dir/$name.svdag" \
    --work "$dir/$name.work" 2>"$dir/$name.err") &
  pid=$!
  wait_stopped "$pid" "$name: the build" "$dir/$name.err"
  "$@"
  kill -CONT "$pid"
  code=0
  # A build that waits on a FIFO never ends: 120 s is a hang, not a slow build.
  timeout 120 tail --pid="$pid" -f /dev/null || fail "$name: the build hangs: $(cat "$dir/$name.err")"
  wait "$pid" || code=$?
  pid=
}
to_symlink() { rm "$dir/in/Map-COL.jpg" && ln -s ../secret.jpg "$dir/in/Map-COL.jpg"; }
to_fifo() { rm "$dir/in/Map-COL.jpg" && mkfifo "$dir/in/Map-COL.jpg"; }
put_back() { rm -f "$dir/in/Map-COL.jpg" && cp "$dir/texture.orig" "$dir/in/Map-COL.jpg"; }

held symlink to_symlink
[ $code -ne 0 ] && grep -q "LeePerrySmith.mtl:[0-9]*.*Map-COL.jpg: resolves outside the folder" "$dir/symlink.err" ||
  fail "a texture swapped for a symlink out of the folder: exit $code, $(cat "$dir/symlink.err")"
[ ! -e "$dir/symlink.svdag" ] || fail "a texture swapped for a symlink out: an output was written"
put_back
held fifo to_fifo
[ $code -ne 0 ] && grep -q "LeePerrySmith.mtl:[0-9]*.*Map-COL.jpg: not a regular file (a FIFO)" "$dir/fifo.err" ||
  fail "a texture swapped for a FIFO: exit $code, $(cat "$dir/fifo.err")"
put_back
held same true
[ $code -eq 0 ] || fail "the texture as it was: exit $code, $(cat "$dir/same.err")"
echo "side_file_swap_test: ok"
