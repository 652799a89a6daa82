#!/usr/bin/env bash
# The colour merge's journal records (docs/robustness.md): a build killed
# in the middle of its colour merge keeps the colour levels it finished, one
# killed after it (in the write) keeps them all, one whose level file was
# damaged makes only that level again; each rerun gives the bytes of an
# uninterrupted build. A crash point at the first level the rerun would make
# beyond those kills it: the levels it keeps are not made again.
#   tests/colour_merge_resume_test.sh SVODAG_BINARY DATA_DIR
set -euo pipefail
svodag=$1
data=$2
[ -f "$data/LeePerrySmith.ply" ] || { echo "colour_merge_resume_test: FAIL: no sample data in $data" >&2; exit 1; }
source "$(dirname "$0")/test_lib.sh"
dir=$work
hide_kill_notices
mesh=$data/LeePerrySmith.ply
# 8 colour levels (0..7).
grid=(--depth 7 --tile-depth 4 --threads 2 --memory 128M --progress none)
"$svodag" build "$mesh" "${grid[@]}" -o "$dir/reference.svdag" >/dev/null || fail "the reference build failed"

killed() {  # POINT: a build killed there (137), its work directory left
  local code=0
  SVODAG_CRASH_AT=$1 "$svodag" build "$mesh" "${grid[@]}" -o "$dir/out.svdag" --work "$dir/work" \
    --keep-work >/dev/null 2>&1 || code=$?
  [ $code -eq 137 ] || fail "$1: expected the build to be killed (137), it exited $code"
}
resumed() {  # POINT WHAT: the rerun, killed at POINT if it makes more levels than it should
  local code=0
  SVODAG_CRASH_AT=$1 "$svodag" build "$mesh" "${grid[@]}" -o "$dir/out.svdag" --work "$dir/work" \
    --keep-work >/dev/null 2>"$dir/err" || code=$?
  [ $code -eq 0 ] || fail "$2: the rerun exited $code (made colour levels it had): $(cat "$dir/err")"
  cmp -s "$dir/out.svdag" "$dir/reference.svdag" || fail "$2: the output differs from the uninterrupted build's"
}

# Killed before level 5 is made: levels 0..4 are kept, 5..7 made (3 of them).
rm -rf "$dir/work" "$dir/out.svdag"
killed colour-level:6
[ "$(grep -c '^colour-level ' "$dir/work/journal")" -eq 5 ] || fail "colour-level:6: not 5 colour level records"
resumed colour-level:4 "killed in the colour merge"
# Killed in the write: every colour level is kept.
rm -rf "$dir/work" "$dir/out.svdag"
killed write-section:3
resumed colour-level:1 "killed in the write"
# A level's file damaged after its record: that level alone is made again.
rm -rf "$dir/work" "$dir/out.svdag"
killed write-section:3
level=$dir/work/levels/level-06.colour
dd if="$level" bs=1 skip=100 count=1 status=none | LC_ALL=C tr '\000-\377' '\001-\377\000' |
  dd of="$level" bs=1 seek=100 conv=notrunc status=none
resumed colour-level:2 "a damaged colour level"
echo "colour_merge_resume_test: ok"
