#!/usr/bin/env bash
# A .vdb changed while `svodag import --vdb` reads it: an I/O error naming
# the file ("the file changed while being read", exit 5) and no output, never
# a crash report or voxels of half of each file. The reader (a child of the
# import) is held at SVODAG_CRASH_AT=vdb-grids-read:1:stop, after OpenVDB
# has read the grids' headers and before their voxels, while the file is cut
# short, rewritten in place, or replaced by rename; then it is let go.
#   tests/vdb_changed_test.sh SVODAG MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
"$svodag" build "$mesh" -o "$work/in.svdag" --depth 6 --threads 1 --progress none 2>/dev/null
"$svodag" export --vdb "$work/in.svdag" "$work/good.vdb" 2>/dev/null
size=$(stat -c %s "$work/good.vdb")

# changed HOW: the import with the file changed HOW while it is held.
changed() {
  cp "$work/good.vdb" "$work/in.vdb"
  rm -f "$work/out.svdag"
  SVODAG_CRASH_AT=vdb-grids-read:1:stop "$svodag" import --vdb "$work/in.vdb" \
    -o "$work/out.svdag" 2>"$work/err" &
  pid=$!
  local reader
  reader=$(server_child)
  wait_stopped "$reader"
  case $1 in
    cut) truncate -s $((size / 2)) "$work/in.vdb" ;;
    rewritten) printf 'xxxxxxxx' | dd of="$work/in.vdb" bs=1 seek=$((size - 64)) conv=notrunc 2>/dev/null ;;
    replaced) cp "$work/good.vdb" "$work/new.vdb" && mv "$work/new.vdb" "$work/in.vdb" ;;
  esac
  kill -CONT "$reader"
  local rc=0
  wait "$pid" || rc=$?
  pid=
  [ "$rc" = 5 ] || fail "$1: the import exited $rc, expected 5 (I/O): $(cat "$work/err")"
  grep -q "in.vdb: the file changed while being read" "$work/err" || fail "$1: its message: $(cat "$work/err")"
  [ ! -e "$work/out.svdag" ] || fail "$1: an output was written from a changed file"
}
changed cut
changed rewritten
changed replaced
# Held and let go unchanged, the import is the one never held.
cp "$work/good.vdb" "$work/in.vdb"
"$svodag" import --vdb "$work/in.vdb" -o "$work/plain.svdag" 2>/dev/null
SVODAG_CRASH_AT=vdb-grids-read:1:stop "$svodag" import --vdb "$work/in.vdb" -o "$work/held.svdag" 2>"$work/err" &
pid=$!
reader=$(server_child)
wait_stopped "$reader"
kill -CONT "$reader"
wait "$pid" || fail "the import held and let go failed: $(cat "$work/err")"
pid=
cmp -s "$work/plain.svdag" "$work/held.svdag" || fail "the import held differs from the plain one"
echo "vdb_changed_test: ok"
