#!/usr/bin/env bash
# Colour through the tiled build, end to end (docs/colour.md): a build
# killed in the middle of its tiles or of its merge resumes to the same
# colour level files as an uninterrupted build; plan, tile and merge give
# them too; --no-colour builds without them; --colour-error is checked.
#   tests/colour_resume_test.sh SVODAG_BINARY DATA_DIR
# DATA_DIR holds LeePerrySmith.{obj,mtl,ply} and Map-COL.jpg (data/colour/lee-perry-smith).
set -euo pipefail
svodag=$1
data=$2
[ -f "$data/LeePerrySmith.obj" ] || { echo "colour_resume_test: FAIL: no sample data in $data" >&2; exit 1; }
source "$(dirname "$0")/test_lib.sh"
dir=$work
hide_kill_notices
cp "$data/LeePerrySmith.obj" "$data/LeePerrySmith.mtl" "$data/Map-COL.jpg" "$dir/"
cp "$dir/Map-COL.jpg" "$dir/texture.orig"  # to put back as it was (a new time: the bytes count)
mesh=$dir/LeePerrySmith.obj
grid=(--depth 7 --tile-depth 4 --threads 2 --memory 128M --progress none)

# A build, or a merge, of a coloured mesh: done, or refused by the writer
# (which does not write colour yet) once the colour levels are in the work directory.
finished() {
  local code=0
  "$@" 2>"$dir/err" || code=$?
  [ $code -eq 0 ] || grep -q "colour attributes are not written yet" "$dir/err" ||
    { cat "$dir/err" >&2; return 1; }
}
same_colours() {  # WORK: its colour levels are the reference's
  local g
  for g in 00 01 02 03 04 05 06 07; do
    cmp -s "$dir/reference.work/levels/level-$g.colour" "$1/levels/level-$g.colour" ||
      fail "$2: colour level $g differs from the uninterrupted build's"
  done
}

finished "$svodag" build "$mesh" "${grid[@]}" -o "$dir/reference.svdag" --work "$dir/reference.work" --keep-work ||
  fail "the reference build failed"
[ "$(stat -c %s "$dir/reference.work/levels/level-07.colour")" -gt 30000 ] || fail "no voxel colours"

# 8 colour levels (0..7), 6 merged levels below the root before them.
for point in tile-built:3 tile-journaled:20 merge-level:2 colour-level:1 colour-level:6; do
  work=$dir/work
  rm -rf "$work" "$dir/out.svdag"
  code=0
  SVODAG_CRASH_AT=$point "$svodag" build "$mesh" "${grid[@]}" -o "$dir/out.svdag" --work "$work" --keep-work 2>/dev/null || code=$?
  [ $code -eq 137 ] || fail "$point: expected the build to be killed (137), it exited $code"
  [ -e "$dir/out.svdag" ] && fail "$point: the output exists after the kill"
  finished "$svodag" build "$mesh" "${grid[@]}" -o "$dir/out.svdag" --work "$work" --keep-work ||
    fail "$point: the rerun failed"
  same_colours "$work" "$point"
done

# The cluster's steps: plan, two shards, merge.
"$svodag" plan "$mesh" "${grid[@]}" --work "$dir/plan" >/dev/null
"$svodag" tile --work "$dir/plan" --shard 0/2 --threads 1 >/dev/null
# The texture changed after the plan: its tiles would mix two textures.
printf '\n' >>"$dir/Map-COL.jpg"
code=0
"$svodag" tile --work "$dir/plan" --shard 1/2 --threads 2 >/dev/null 2>"$dir/err" || code=$?
[ $code -eq 2 ] && grep -q "side_files\..*/Map-COL.jpg\.xxh3" "$dir/err" && grep -q "svodag plan again" "$dir/err" ||
  fail "a texture changed after the plan: exit $code, $(cat "$dir/err")"
cp "$dir/texture.orig" "$dir/Map-COL.jpg"
"$svodag" tile --work "$dir/plan" --shard 1/2 --threads 2 >/dev/null
finished "$svodag" merge --work "$dir/plan" -o "$dir/merged.svdag" --keep-work || fail "the merge failed"
same_colours "$dir/plan" "plan, tile, merge"

# Compact levels keep the colour (docs/format.md, section 16): the build
# gives the bytes of the plain build converted, after a kill in the compact
# stage or in the write too, and so does merge --encoding compact; converted
# back, the plain file's bytes.
"$svodag" convert "$dir/reference.svdag" -o "$dir/convert-48.svdag" --encoding compact
"$svodag" convert "$dir/reference.svdag" -o "$dir/convert-8.svdag" --encoding compact --symmetry 8
"$svodag" convert "$dir/convert-48.svdag" -o "$dir/back.svdag" --encoding plain
cmp -s "$dir/back.svdag" "$dir/reference.svdag" || fail "plain -> compact -> plain changed the bytes"
"$svodag" build "$mesh" "${grid[@]}" --encoding compact -o "$dir/c.svdag" --work "$dir/c.work" 2>/dev/null
cmp -s "$dir/c.svdag" "$dir/convert-48.svdag" || fail "build --encoding compact: not the bytes of convert"
for point in compact-level:2 write-section:5; do
  rm -rf "$dir/c.work" "$dir/c.svdag"
  code=0
  SVODAG_CRASH_AT=$point "$svodag" build "$mesh" "${grid[@]}" --encoding compact -o "$dir/c.svdag" --work "$dir/c.work" 2>/dev/null || code=$?
  [ $code -eq 137 ] || fail "compact $point: expected the build to be killed (137), it exited $code"
  "$svodag" build "$mesh" "${grid[@]}" --encoding compact -o "$dir/c.svdag" --work "$dir/c.work" 2>/dev/null ||
    fail "compact $point: the rerun failed"
  cmp -s "$dir/c.svdag" "$dir/convert-48.svdag" || fail "compact $point: the resumed build differs from convert's"
done
"$svodag" merge --work "$dir/plan" -o "$dir/merged-c.svdag" --encoding compact --symmetry 8 --keep-work 2>/dev/null
cmp -s "$dir/merged-c.svdag" "$dir/convert-8.svdag" || fail "plan/tile/merge --encoding compact differs"

# --no-colour: the file of a build without colour, and no colour levels.
"$svodag" build "$mesh" "${grid[@]}" --no-colour -o "$dir/plain.svdag" --work "$dir/plain.work" --keep-work 2>/dev/null ||
  fail "--no-colour failed"
"$svodag" verify "$dir/plain.svdag" >/dev/null
ls "$dir/plain.work/levels/"*.colour >/dev/null 2>&1 && fail "--no-colour wrote colour levels"
code=0
"$svodag" build "$mesh" "${grid[@]}" --colour-error 256 -o "$dir/bad.svdag" 2>"$dir/err" || code=$?
[ $code -ne 0 ] && grep -q -- "--colour-error" "$dir/err" || fail "--colour-error 256 was not refused (exit $code)"
# A side file of the mesh's colour (its MTL library, its texture) changed
# between the kill and the rerun is refused, naming it, as a changed mesh is
# (the work directory's tiles were made from the old one); as it was (its
# bytes), the build resumes to the uninterrupted build's bytes.
cp "$dir/LeePerrySmith.mtl" "$dir/mtl.orig"
work=$dir/side.work
rm -rf "$work" "$dir/side.svdag"
code=0
SVODAG_CRASH_AT=tile-built:3 "$svodag" build "$mesh" "${grid[@]}" -o "$dir/side.svdag" --work "$work" 2>/dev/null || code=$?
[ $code -eq 137 ] || fail "side files: expected the build to be killed (137), it exited $code"
grep -q '"side_files"' "$work/manifest.json" && grep -q 'Map-COL.jpg' "$work/manifest.json" &&
  grep -q 'LeePerrySmith.mtl' "$work/manifest.json" || fail "the manifest names no side files: $(cat "$work/manifest.json")"
for side in Map-COL.jpg LeePerrySmith.mtl; do
  printf '\n' >>"$dir/$side"  # a byte more: after the JPEG's end, an empty line of the MTL
  code=0
  "$svodag" build "$mesh" "${grid[@]}" -o "$dir/side.svdag" --work "$work" 2>"$dir/err" || code=$?
  [ $code -eq 2 ] && grep -q "side_files\..*/$side\.xxh3" "$dir/err" && grep -q "give --force" "$dir/err" ||
    fail "a changed $side: exit $code, $(cat "$dir/err")"
  [ -e "$dir/side.svdag" ] && fail "a changed $side: an output was written"
  cp "$dir/texture.orig" "$dir/Map-COL.jpg"
  cp "$dir/mtl.orig" "$dir/LeePerrySmith.mtl"
done
# Saved over during the build (held after the scan): refused before the write.
rm -rf "$dir/held.svdag" "$dir/held.work"
SVODAG_CRASH_AT=scan-done:1:stop "$svodag" build "$mesh" "${grid[@]}" -o "$dir/held.svdag" --work "$dir/held.work" 2>"$dir/err" &
pid=$!
wait_stopped "$pid" "held: the build" "$dir/err"
printf '\n' >>"$dir/Map-COL.jpg"
kill -CONT "$pid"
code=0
wait "$pid" || code=$?
[ $code -eq 3 ] && grep -q "changed during the build" "$dir/err" && grep -q "side_files\..*/Map-COL.jpg\.xxh3" "$dir/err" ||
  fail "a texture saved over during the build: exit $code, $(cat "$dir/err")"
[ ! -e "$dir/held.svdag" ] || fail "a texture saved over during the build: an output was written"
cp "$dir/texture.orig" "$dir/Map-COL.jpg"
finished "$svodag" build "$mesh" "${grid[@]}" -o "$dir/side.svdag" --work "$work" --keep-work ||
  fail "side files as they were: the rerun failed"
same_colours "$work" "side files as they were"
cmp -s "$dir/side.svdag" "$dir/reference.svdag" || fail "side files as they were: the output differs"
echo "colour_resume_test: ok"
