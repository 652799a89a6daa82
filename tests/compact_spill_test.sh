#!/usr/bin/env bash
# The compact stage spills past its share of --memory (docs/compact.md,
# "Out of core"): the bunny at depth 13 with --memory 64M, which stopped with
# exit 7 when the stage held its levels in memory, must finish with the bytes
# of the build with ample memory and peak within 1.1 x the budget (the bar of
# tests/memory_test.sh); killed while it spills, the rerun gives the same bytes.
#   tests/compact_spill_test.sh SVODAG_BINARY MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
dir=$work
hide_kill_notices
source "$(dirname "$0")/memory_bar_lib.sh"
args=(build "$mesh" --depth 13 --threads 2 --progress none --encoding compact)

"$svodag" "${args[@]}" -o "$dir/ample.svdag" 2>/dev/null

kb=$(peak_kb "$dir" "$svodag" "${args[@]}" --memory 64M -o "$dir/small.svdag")
cmp -s "$dir/small.svdag" "$dir/ample.svdag" || fail "the spilled build differs from the one in memory"
within_bar "$kb" 64 "the build with --memory 64M"

# Killed after the third level of the stage (the largest levels, spilled), then resumed.
out="$dir/resumed.svdag"
set +e
SVODAG_CRASH_AT=compact-level:3 "$svodag" "${args[@]}" --memory 64M -o "$out" --work "$dir/work" \
  2>/dev/null; code=$?
set -e
[ $code -eq 137 ] || fail "expected the build to be killed in the stage (137), it exited $code"
[ -e "$out" ] && fail "the output exists after the kill"
"$svodag" "${args[@]}" --memory 64M -o "$out" --work "$dir/work" 2>"$dir/err" ||
  fail "the rerun failed: $(cat "$dir/err")"
cmp -s "$out" "$dir/ample.svdag" || fail "the resumed spilled build differs"
echo "compact_spill_test: ok"
