#!/usr/bin/env bash
# A corrupt .vdb that sends the reader into a loop: the reader (a child of
# `svodag import --vdb`) is bounded in CPU time, so the import ends with
# "IN.vdb: corrupt or unreadable OpenVDB file (the reader ran past its CPU
# time limit ...)", exit 3, and no output. The loop is the reader held
# spinning at a crash point (SVODAG_CRASH_AT=NAME:1:spin) while it reads the
# grids and while it expands the voxels, under a floor of 1 s
# (SVODAG_VDB_CPU_SECONDS=1) and --memory 16M (1 s more to read); CPU time
# is spent deterministically.
#   tests/vdb_loop_test.sh SVODAG MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
"$svodag" build "$mesh" -o "$work/in.svdag" --depth 6 --threads 1 --progress none 2>/dev/null
"$svodag" export --vdb "$work/in.svdag" "$work/in.vdb" 2>/dev/null
# The same floor lets the file's own import through.
SVODAG_VDB_CPU_SECONDS=1 "$svodag" import --vdb "$work/in.vdb" -o "$work/plain.svdag" --memory 16M \
  2>"$work/err" || fail "the import under a floor of 1 s failed: $(cat "$work/err")"
for point in vdb-grids-read vdb-voxels; do
  rm -f "$work/out.svdag"
  rc=0
  SVODAG_VDB_CPU_SECONDS=1 SVODAG_CRASH_AT=$point:1:spin \
    "$svodag" import --vdb "$work/in.vdb" -o "$work/out.svdag" --memory 16M 2>"$work/err" || rc=$?
  [ "$rc" = 3 ] || fail "$point: the import exited $rc, expected 3 (input): $(cat "$work/err")"
  grep -q "in.vdb: corrupt or unreadable OpenVDB file (the reader ran past its CPU time limit of 2 s" \
    "$work/err" || fail "$point: its message: $(cat "$work/err")"
  [ ! -e "$work/out.svdag" ] || fail "$point: an output was written"
done
echo "vdb_loop_test: ok"
