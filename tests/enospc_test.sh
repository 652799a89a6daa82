#!/usr/bin/env bash
# A full disk met anywhere a build, import or export does I/O ends in exit 5
# with the kind line "svodag: failure-kind: disk-full" (docs/robustness.md):
# the errno travels in the Error, through rethrows and std::filesystem's
# error codes. Each place is reached by a crash point in mode enospc
# (core/crash_point.h), which fails the call there as ENOSPC would.
#   tests/enospc_test.sh SVODAG_BINARY MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
dir=$work
args=(build "$mesh" --depth 7 --tile-depth 5 --threads 1 --progress none)
# full_disk POINT MESSAGE COMMAND...: with POINT failing as ENOSPC, COMMAND exits
# 5 with the error line MESSAGE, and then the kind line.
full_disk() {
  local point=$1 message=$2 code=0
  shift 2
  SVODAG_CRASH_AT=$point:1:enospc "$@" 2>"$dir/err" || code=$?
  [ "$code" -eq 5 ] || fail "$point: $* exited $code, not 5: $(cat "$dir/err")"
  [ "$(tail -2 "$dir/err" | head -1)" = "$message" ] ||
    fail "$point: the message is $(tail -2 "$dir/err" | head -1), not $message"
  [ "$(tail -1 "$dir/err")" = "svodag: failure-kind: disk-full" ] ||
    fail "$point: no disk-full line: $(cat "$dir/err")"
}
disk_full="No space left on device (the disk is full)"

# The work directory: its artifacts removed (a new one), its levels listed (the merge).
full_disk workdir-remove "svodag: error: $dir/a.work/bins: cannot remove: $disk_full" \
  "$svodag" "${args[@]}" -o "$dir/a.svdag" --work "$dir/a.work"
full_disk workdir-list "svodag: error: $dir/b.work/levels: cannot list: $disk_full" \
  "$svodag" "${args[@]}" -o "$dir/b.svdag" --work "$dir/b.work"
# Resume: the manifest read.
full_disk resume-read "svodag: error: $dir/c.work/manifest.json: cannot read: $disk_full" \
  "$svodag" "${args[@]}" -o "$dir/c.svdag" --work "$dir/c.work"
# ... and none of them lost the work: the same command finishes.
"$svodag" "${args[@]}" -o "$dir/b.svdag" --work "$dir/b.work" 2>"$dir/err" ||
  fail "the build after the full disk failed: $(cat "$dir/err")"

# Metadata: an import's source size; the OpenVDB reader's child's error, sent to the parent.
"$svodag" export --vdb "$dir/b.svdag" "$dir/b.vdb" 2>"$dir/err" || fail "export: $(cat "$dir/err")"
full_disk file-size "svodag: error: $dir/b.vdb: cannot read its size: $disk_full" \
  "$svodag" import --vdb "$dir/b.vdb" -o "$dir/d.svdag"
full_disk vdb-grids-read "svodag: error: crash point vdb-grids-read: a write: $disk_full" \
  "$svodag" import --vdb "$dir/b.vdb" -o "$dir/d.svdag"

# The VDB writer checks its stream: a write cut short (here by the file size
# limit, EFBIG) is an I/O error naming its cause, and leaves no file.
code=0
(ulimit -f 1 && "$svodag" export --vdb "$dir/b.svdag" "$dir/e.vdb") 2>"$dir/err" || code=$?
[ "$code" -eq 5 ] || fail "an export past the file size limit exited $code: $(cat "$dir/err")"
grep -q "e.vdb: cannot write the grid: File too large$" "$dir/err" ||
  fail "an export past the file size limit: $(cat "$dir/err")"
[ -z "$(ls "$dir" | grep '^e\.vdb')" ] || fail "an export cut short left $(ls "$dir" | grep '^e\.vdb')"
echo "enospc_test: ok"
