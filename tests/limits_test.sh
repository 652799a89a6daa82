#!/usr/bin/env bash
# The limits on one build (docs/robustness.md, "Limits on a build"): past
# --max-voxels or --max-disk the build stops at the next check with exit 7
# (or, up front, a triangle alone over --max-voxels) and says which limit,
# where and by how much; its finished tiles stay, and
# the same command with a larger limit continues and writes the bytes of a
# build without limits. Too little free space (a figure the test injects:
# SVODAG_TEST_FREE_BYTES) is refused before the write, exit 5.
#   tests/limits_test.sh SVODAG_BINARY MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
dir=$work
# One thread: the tiles are built in one order, so the tile a limit stops at is known.
args=(build "$mesh" --depth 8 --tile-depth 5 --threads 1 --progress none)
expect() { # expect CODE MESSAGE COMMAND...: the exit code and stderr's exact last error line
  local want=$1 message=$2 code=0
  shift 2
  "$@" 2>"$dir/err" || code=$?
  [ "$code" -eq "$want" ] || fail "$* exited $code, not $want: $(cat "$dir/err")"
  [ "$(grep -v '^svodag: failure-kind: ' "$dir/err" | tail -1)" = "$message" ] || fail "$*: the message is
  $(tail -1 "$dir/err")
not
  $message"
}
# disk_full_kind: the last stderr line of the last expect is the one a full disk adds.
disk_full_kind() {
  [ "$(tail -1 "$dir/err")" = "svodag: failure-kind: disk-full" ] ||
    fail "a refusal for space ends without its failure-kind line: $(cat "$dir/err")"
}
no_failure_kind() {
  grep -q '^svodag: failure-kind: ' "$dir/err" && fail "not a full disk, yet: $(cat "$dir/err")"
  return 0
}

"$svodag" "${args[@]}" -o "$dir/reference.svdag" 2>/dev/null

# --- voxels: stopped at a tile, the finished tiles kept, continued ------------
expect 7 "svodag: error: the build exceeded its limit of 1000 voxels at tile 269 (3219 voxels in its finished tiles; they are kept: run it again with a larger --max-voxels to continue)" \
  "$svodag" "${args[@]}" -o "$dir/out.svdag" --max-voxels 1000
[ -e "$dir/out.svdag" ] && fail "an output exists after the voxel limit"
[ "$(grep -c '^tile ' "$dir/out.svdag.work/journal")" -eq 1 ] || fail "not one finished tile in the journal"
"$svodag" "${args[@]}" -o "$dir/out.svdag" --max-voxels 1000000 2>"$dir/err" || fail "the continued build failed: $(cat "$dir/err")"
grep -q "(1 reused)" "$dir/err" || fail "the continued build did not reuse the finished tile: $(cat "$dir/err")"
cmp -s "$dir/out.svdag" "$dir/reference.svdag" || fail "the continued build differs from the reference"
[ -e "$dir/out.svdag.work" ] && fail "the work directory was left after the build"
# A limit the finished tiles are over already stops before any tile.
"$svodag" "${args[@]}" -o "$dir/again.svdag" --work "$dir/again.work" --max-voxels 1000 2>/dev/null || true
expect 7 "svodag: error: the build exceeded its limit of 10 voxels before building the tiles (3219 voxels in its finished tiles; they are kept: run it again with a larger --max-voxels to continue)" \
  "$svodag" "${args[@]}" -o "$dir/again.svdag" --work "$dir/again.work" --max-voxels 10

# One triangle of area 32768 square voxels touches at least 32768 / sqrt(2)
# voxels: refused while partitioning, before any tile.
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$dir/big.obj"
expect 7 "svodag: error: the build would exceed its limit of 1000 voxels: a triangle of $dir/big.obj alone touches at least 23170 voxels (its area is 32768 square voxels; give a larger --max-voxels or a smaller depth)" \
  "$svodag" build "$dir/big.obj" --depth 8 --progress none -o "$dir/big.svdag" --max-voxels 1000
grep -q '^partition ' "$dir/big.svdag.work/journal" && fail "the triangle over the limit was partitioned"
# ... and that figure is a lower bound: the build has more.
"$svodag" build "$dir/big.obj" --depth 8 --progress none -o "$dir/big.svdag" 2>"$dir/err"
voxels=$(sed -n 's/.* -> \([0-9]*\) voxels .*/\1/p' "$dir/err")
[ "$voxels" -ge 23170 ] || fail "the triangle has $voxels voxels, fewer than its lower bound"

# --- disk: refused before the bins, before the merge, at a tile ---------------
expect 7 "svodag: error: the build exceeded its limit of 1000 bytes in its work directory before partitioning the triangles (it holds 0 bytes and needs about 9192640 more; its finished work is kept: run it again with a larger --max-disk to continue)" \
  "$svodag" "${args[@]}" -o "$dir/disk.svdag" --max-disk 1000
grep -q '^partition ' "$dir/disk.svdag.work/journal" && fail "bins were written past --max-disk"
# 9192640 bytes for the bins (estimated) fit; 8495096 of bins and 253440 of tiles, then 3 x the tiles for the merge do not.
expect 7 "svodag: error: the build exceeded its limit of 9200000 bytes in its work directory before merging the tiles (it holds 8724216 bytes and needs about 760320 more; its finished work is kept: run it again with a larger --max-disk to continue)" \
  "$svodag" "${args[@]}" -o "$dir/disk.svdag" --max-disk 9200000
"$svodag" "${args[@]}" -o "$dir/disk.svdag" --max-disk 1G 2>"$dir/err" || fail "the build with a larger --max-disk failed: $(cat "$dir/err")"
grep -q "(188 reused)" "$dir/err" || fail "the build with a larger --max-disk did not reuse the tiles: $(cat "$dir/err")"
cmp -s "$dir/disk.svdag" "$dir/reference.svdag" || fail "the build continued past --max-disk differs from the reference"
# Bins and one tile from a run stopped by --max-voxels; the next tiles pass 8500000 bytes.
"$svodag" "${args[@]}" -o "$dir/tile.svdag" --work "$dir/tile.work" --max-voxels 1000 2>/dev/null && fail "--max-voxels 1000 did not stop the build"
expect 7 "svodag: error: the build exceeded its limit of 8500000 bytes in its work directory at tile 268 (it holds 8502043 bytes; its finished work is kept: run it again with a larger --max-disk to continue)" \
  "$svodag" "${args[@]}" -o "$dir/tile.svdag" --work "$dir/tile.work" --max-disk 8500000

# --- free space: refused before the write, exit 5 -----------------------------
SVODAG_TEST_FREE_BYTES=1000 expect 5 "svodag: error: 1000 bytes left on the file system of $dir/free.svdag.work, the build needs about 9192640 more for partitioning the triangles (nothing finished was lost; free some space and run the same command again)" \
  "$svodag" "${args[@]}" -o "$dir/free.svdag"
disk_full_kind
[ -e "$dir/free.svdag" ] && fail "an output exists after a refusal for space"
# With the bins there (tile.work, above), the tiles need room for one more tile (at least 1 MiB).
SVODAG_TEST_FREE_BYTES=1000 expect 5 "svodag: error: 1000 bytes left on the file system of $dir/tile.work, the build needs about 1048576 more for building the tiles (nothing finished was lost; free some space and run the same command again)" \
  "$svodag" "${args[@]}" -o "$dir/tile.svdag" --work "$dir/tile.work"
disk_full_kind
# An I/O failure that is not the disk's, its message holding a full disk's
# words (the input's name): no failure-kind line.
mkfifo "$dir/No space left on device.ply"
expect 5 "svodag: error: $dir/No space left on device.ply: not a regular file (a FIFO)" \
  "$svodag" build "$dir/No space left on device.ply" --depth 4 --progress none -o "$dir/fifo.svdag"
no_failure_kind
echo "limits_test: ok"
