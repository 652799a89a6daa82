#!/usr/bin/env bash
# The memory bar with colour (issue 19, docs/memory.md): a coloured build
# holds --memory to 1.1 times after its tiles too (the colour merge and the
# writer's counts and colour levels).
#   tests/colour_memory_test.sh SVODAG_BINARY DATA_DIR
set -euo pipefail
svodag=$1
data=$2
source "$(dirname "$0")/test_lib.sh"
. "$(dirname "$0")/memory_bar_lib.sh"

# The head scan's PLY (vertex colours) at depth 12 on one thread: its
# counts held as u64 beside its mapped levels took 2.6 times 64 MiB.
kb=$(peak_kb "$work" "$svodag" build "$data/LeePerrySmith.ply" -o "$work/small.svdag" \
  --depth 12 --threads 1 --memory 64M --progress none)
within_bar "$kb" 64 "the coloured depth-12 build with --memory 64M"
"$svodag" verify "$work/small.svdag" >/dev/null || fail "verify of the --memory 64M file"
# The same with compact levels: the writer's counts of a compact DAG in
# their widths, each compact level unmapped once counted (at this depth the
# counts as u64 stayed under the bar too: 58 MiB on main at c18c2e0).
compact_kb=$(peak_kb "$work" "$svodag" build "$data/LeePerrySmith.ply" -o "$work/compact.svdag" \
  --depth 12 --threads 1 --memory 64M --encoding compact --progress none)
within_bar "$compact_kb" 64 "the coloured compact depth-12 build with --memory 64M"
"$svodag" verify "$work/compact.svdag" >/dev/null || fail "verify of the compact --memory 64M file"
echo "colour_memory_test: ok ($kb kB, compact $compact_kb kB)"
