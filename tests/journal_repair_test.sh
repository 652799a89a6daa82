#!/usr/bin/env bash
# The journal's torn-tail repair that fails is an I/O error naming the
# journal (docs/robustness.md): never exit 70 (a std::filesystem call that
# throws) and never a repair skipped in silence; so is a status of the
# plan a shard cannot read. The build is held at the
# repair (crash point journal-repair, mode stop) while the folder above its
# work directory becomes a symlink loop (ELOOP) or a regular file (ENOTDIR).
#   tests/journal_repair_test.sh SVODAG_BINARY MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
dir=$work
mkdir -p "$dir/real"
ln -s real "$dir/link"
args=(build "$mesh" --depth 6 --tile-depth 4 --threads 1 --progress none -o "$dir/out.svdag"
  --work "$dir/link/w")
"$svodag" "${args[@]}" 2>"$dir/err" || fail "the first build: $(cat "$dir/err")"
journal=$dir/link/w/journal
[ -s "$journal" ] || fail "the named work directory kept no journal"
rm "$dir/out.svdag"  # each build below writes it anew

# repair_fails WHAT ERRNO_TEXT: the build, held at the repair of a torn
# tail while WHAT replaces the link, exits 5 naming the journal and ERRNO_TEXT.
repair_fails() {
  local swap=$1 reason=$2 code=0
  rm -f "$dir/link"
  ln -s real "$dir/link"
  printf 'tile 1 torn' >>"$journal"  # no checksum, no newline: a torn tail
  SVODAG_CRASH_AT=journal-repair:1:stop "$svodag" "${args[@]}" 2>"$dir/err" &
  pid=$!
  wait_stopped "$pid" "the build" "$dir/err"
  rm "$dir/link"
  eval "$swap"
  kill -CONT "$pid"
  wait "$pid" || code=$?
  pid=
  [ "$code" -eq 5 ] || fail "$swap: the build exited $code, not 5: $(cat "$dir/err")"
  [ "$(head -1 "$dir/err")" = "svodag: error: $journal: cannot repair the journal: $reason" ] ||
    fail "$swap: $(cat "$dir/err")"
  # The torn tail is still there, the finished work with it.
  [ "$(tail -c 11 "$dir/real/w/journal")" = "tile 1 torn" ] || fail "$swap: the journal changed"
}
repair_fails 'ln -s link "$dir/link"' "Too many levels of symbolic links"
repair_fails ': >"$dir/link"' "Not a directory"

# With the folder back, the same build repairs the tail and finishes.
rm -f "$dir/link"
ln -s real "$dir/link"
"$svodag" "${args[@]}" 2>"$dir/err" || fail "the build after the repair failed: $(cat "$dir/err")"
[ "$(tail -c 1 "$dir/real/w/journal" | od -An -c | tr -d ' ')" = '\n' ] ||
  fail "the torn tail was not cut"
# The same for the status a shard reads of its plan: a work directory under
# a symlink loop is an I/O error naming the manifest (it was exit 70).
ln -s loop "$dir/loop"
code=$(exit_of "$svodag" tile --work "$dir/loop/w" --shard 0/1)
[ "$code" = 5 ] || fail "a shard under a symlink loop exited $code: $(cat "$work/err")"
[ "$(head -1 "$work/err")" = "svodag: error: $dir/loop/w/manifest.json: cannot read its status: Too many levels of symbolic links" ] ||
  fail "a shard under a symlink loop: $(cat "$work/err")"
echo "journal_repair_test: ok"
