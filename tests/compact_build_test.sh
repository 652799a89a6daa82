#!/usr/bin/env bash
# `build --encoding compact` reduces the merged levels itself (pipeline/
# compact_stage.h): its file must be byte for byte `svodag convert
# --encoding compact` of the plain build, for every tiling, thread count,
# --memory and group; after kill -9 at points in every stage (the new
# compact stage's included) and after a cancel there, the rerun gives the
# same bytes; so do plan / tile / merge --encoding compact; --memory 64M
# holds at depth 12 as for the plain build (tests/memory_test.sh).
#   tests/compact_build_test.sh SVODAG_BINARY MESH
set -euo pipefail
set -m  # background jobs keep their signals (the cancel below)
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
dir=$work
hide_kill_notices
. "$(dirname "$0")/memory_bar_lib.sh"
args=(build "$mesh" --depth 9 --progress none)

"$svodag" "${args[@]}" -o "$dir/plain.svdag" 2>/dev/null
for group in 8 48; do
  "$svodag" convert "$dir/plain.svdag" -o "$dir/convert-$group.svdag" --encoding compact --symmetry $group
  # Layouts 1 and 2 both (docs/format.md, section 14): every comparison below covers a
  # file that mixes them.
  layouts=$(python3 "$(dirname "$0")/support/compact_layouts.py" "$dir/convert-$group.svdag")
  [ "$layouts" = "1 2" ] || fail "group $group: the converted file's layouts are '$layouts', not both 1 and 2"
done

# Every tiling, thread count and memory budget, both groups.
for group in 8 48; do
  for setting in "--tile-depth 9 --threads 1" "--tile-depth 7 --threads 2" \
                 "--tile-depth 6 --threads 1 --memory 64M" "--tile-depth 5 --threads 2"; do
    out="$dir/c.svdag"
    rm -f "$out"
    # shellcheck disable=SC2086
    "$svodag" "${args[@]}" $setting --encoding compact --symmetry $group -o "$out" 2>/dev/null
    cmp -s "$out" "$dir/convert-$group.svdag" || fail "group $group, $setting: not the bytes of convert"
  done
done
"$svodag" verify "$dir/convert-48.svdag" >/dev/null

# kill -9 in each stage; the rerun gives the same bytes.
cargs=("${args[@]}" --tile-depth 6 --threads 2 --encoding compact)
ref="$dir/convert-48.svdag"
for point in tile-built:5 merge-level:2 compact-level:1 compact-level:4 compact-level:8 \
             write-section:1 write-section:6; do
  out="$dir/out.svdag"
  work="$dir/work"
  rm -rf "$out" "$work"
  set +e
  SVODAG_CRASH_AT=$point "$svodag" "${cargs[@]}" -o "$out" --work "$work" 2>/dev/null; code=$?
  set -e
  [ $code -eq 137 ] || fail "$point: expected the build to be killed (137), it exited $code"
  [ -e "$out" ] && fail "$point: the output exists after the kill"
  "$svodag" "${cargs[@]}" -o "$out" --work "$work" 2>"$dir/err" || { cat "$dir/err" >&2; fail "$point: the rerun failed"; }
  cmp -s "$out" "$ref" || fail "$point: the resumed compact build differs from convert's"
done

# Killed after the rename: the rerun finds it written; asked for plain
# levels instead, the compact output is not taken for the plain build's.
out="$dir/renamed.svdag"
rm -rf "$out" "$dir/work"
set +e
SVODAG_CRASH_AT=output-renamed:1 "$svodag" "${cargs[@]}" -o "$out" --work "$dir/work" 2>/dev/null; code=$?
set -e
[ $code -eq 137 ] && cmp -s "$out" "$ref" || fail "output-renamed: exit $code, or the output is not whole"
set +e
"$svodag" "${args[@]}" --tile-depth 6 --threads 2 -o "$out" --work "$dir/work" 2>"$dir/err"; code=$?
set -e
grep -q "written already" "$dir/err" && fail "a plain build took the compact output for its own"
[ $code -ne 0 ] || fail "a plain build over the compact output succeeded: $(cat "$dir/err")"
"$svodag" "${cargs[@]}" -o "$out" --work "$dir/work" 2>"$dir/err" || { cat "$dir/err" >&2; fail "output-renamed: the rerun failed"; }
grep -q "written already by this build" "$dir/err" || fail "output-renamed: the rerun says: $(cat "$dir/err")"

# A cancel while the compact stage runs: exit 8, then the rerun resumes.
out="$dir/cancel.svdag"
rm -rf "$out" "$dir/work"
(exec env SVODAG_CRASH_AT=compact-level:3:stop "$svodag" "${cargs[@]}" -o "$out" --work "$dir/work" 2>"$dir/err") &
pid=$!
wait_stopped "$pid" "cancel: the build" "$dir/err"
kill -TERM "$pid"
kill -CONT "$pid"
set +e
wait "$pid"; code=$?
while [ "$code" -eq 147 ]; do wait "$pid"; code=$?; done
set -e
[ "$code" -eq 8 ] || fail "cancel in the compact stage: exit $code, want 8: $(cat "$dir/err")"
[ -e "$out" ] && fail "cancel: the output exists"
"$svodag" "${cargs[@]}" -o "$out" --work "$dir/work" 2>/dev/null || fail "cancel: the rerun failed"
cmp -s "$out" "$ref" || fail "cancel: the resumed compact build differs"

# The build in steps, as a cluster runs it.
plan=("$svodag" plan "$mesh" --depth 9 --tile-depth 6 --work "$dir/plan" --progress none)
"${plan[@]}" >/dev/null 2>&1
for shard in 0 1; do "$svodag" tile --work "$dir/plan" --shard $shard/2 --progress none 2>/dev/null; done
"$svodag" merge --work "$dir/plan" -o "$dir/merged.svdag" --encoding compact --symmetry 8 \
  --progress none 2>/dev/null
cmp -s "$dir/merged.svdag" "$dir/convert-8.svdag" || fail "plan/tile/merge --encoding compact differs"

# --memory holds as for the plain build (tests/memory_test.sh's bar).
kb=$(peak_kb "$dir" "$svodag" build "$mesh" --depth 12 --threads 2 --memory 64M \
  --progress none --encoding compact -o "$dir/d12.svdag")
within_bar "$kb" 64 "the compact depth-12 build with --memory 64M"
echo "compact_build_test: ok"
