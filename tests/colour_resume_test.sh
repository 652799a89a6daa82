#!/usr/bin/env bash
# Colour through the tiled build, end to end (docs/colour.md): a build
# killed in the middle of its tiles or of its merge resumes to the same
# colour level files as an uninterrupted build; plan, tile and merge give
# them too; --no-colour builds without them; --colour-error is checked.
#   tests/colour_resume_test.sh SVODAG_BINARY DATA_DIR
# DATA_DIR holds LeePerrySmith.{obj,mtl,ply} and Map-COL.jpg (data/colour/lee-perry-smith).
set -euo pipefail
exec 2> >(grep -v ' Killed ' >&2)  # bash's notice for each killed child is expected noise
svodag=$1
data=$2
[ -f "$data/LeePerrySmith.obj" ] || { echo "colour_resume_test: FAIL: no sample data in $data" >&2; exit 1; }
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
fail() { echo "colour_resume_test: FAIL: $*" >&2; exit 1; }
cp "$data/LeePerrySmith.obj" "$data/LeePerrySmith.mtl" "$data/Map-COL.jpg" "$dir/"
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
echo "colour_resume_test: ok"
