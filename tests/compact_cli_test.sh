#!/usr/bin/env bash
# The compact encoding through the command line (docs/compact.md):
#   tests/compact_cli_test.sh SVODAG_BINARY MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"

"$svodag" build "$mesh" -o "$work/plain.svdag" --depth 8
# plain -> compact -> plain gives the plain file back, byte for byte
for symmetry in 8 48; do
  "$svodag" convert "$work/plain.svdag" -o "$work/c$symmetry.svdag" --encoding compact --symmetry $symmetry
  "$svodag" verify "$work/c$symmetry.svdag" | grep -q "minimal under $symmetry cube transforms" || fail "verify $symmetry"
  "$svodag" info "$work/c$symmetry.svdag" | grep -q "version 2, compact levels reduced under $symmetry" || fail "info $symmetry"
  "$svodag" convert "$work/c$symmetry.svdag" -o "$work/back$symmetry.svdag" --encoding plain
  cmp "$work/plain.svdag" "$work/back$symmetry.svdag" || fail "the round trip under $symmetry changed the file"
  [ "$(stat -c %s "$work/c$symmetry.svdag")" -lt "$(stat -c %s "$work/plain.svdag")" ] || fail "compact $symmetry is not smaller"
done
# info reads a compact file's levels in place (docs/compact.md, "What
# expands and what does not"): with the expansion's crash point armed it
# prints each level's compact nodes and bytes; --expand adds the plain DAG's
# nodes per level (those of the plain file), and so reaches the crash point.
"$svodag" info "$work/plain.svdag" >"$work/info-plain"
for symmetry in 8 48; do
  SVODAG_CRASH_AT=svdag-expand-compact:1 "$svodag" info "$work/c$symmetry.svdag" >"$work/info$symmetry" ||
    fail "info of a compact file ($symmetry) expanded it"
  [ "$(grep -c '^level .* nodes .* bytes  checksum ' "$work/info$symmetry")" -eq 7 ] ||
    fail "info $symmetry does not list 7 compact levels: $(cat "$work/info$symmetry")"
  grep -q '^level  0 \+1 nodes .*  layout [0-2], [1-8] references' "$work/info$symmetry" || fail "info $symmetry: the root"
  grep -q '^level  6 .*  (4^3 leaf bricks)$' "$work/info$symmetry" || fail "info $symmetry: the leaves"
  grep -q '^plain' "$work/info$symmetry" && fail "info $symmetry printed the plain DAG without --expand"
  # the totals are the levels' sums, the voxels the plain file's
  python3 - "$work/info$symmetry" <<'PY' || fail "info $symmetry: the totals"
import re, sys
text = open(sys.argv[1]).read()
levels = re.findall(r"^level +\d+ +(\d+) nodes +(\d+) bytes .*?(?:(\d+) references|leaf bricks)", text, re.M)
assert int(re.search(r"^nodes +(\d+)$", text, re.M)[1]) == sum(int(n) for n, _, _ in levels), text
assert int(re.search(r"^level bytes (\d+)$", text, re.M)[1]) == sum(int(b) for _, b, _ in levels), text
assert int(re.search(r"^references +(\d+)$", text, re.M)[1]) == sum(int(r or 0) for _, _, r in levels), text
PY
  [ "$(grep '^voxels' "$work/info$symmetry")" = "$(grep '^voxels' "$work/info-plain")" ] || fail "info $symmetry: the voxels"
  "$svodag" info --expand "$work/c$symmetry.svdag" >"$work/expanded$symmetry"
  diff <(sed -n 's/^plain //p' "$work/expanded$symmetry") \
       <(grep -E '^(level|nodes)' "$work/info-plain" | sed 's/  checksum [0-9a-f]*//') ||
    fail "info --expand $symmetry: the plain DAG's nodes per level are not the plain file's"
  [ "$(exit_of env SVODAG_CRASH_AT=svdag-expand-compact:1 "$svodag" info --expand "$work/c$symmetry.svdag")" -eq 137 ] ||
    fail "info --expand $symmetry did not expand"
done
# read_of_changed FILE WHAT OUTPUT ARGS CHANGE...: `svodag ARGS` (ARGS
# split at spaces) held after FILE's validation, before it reads the
# sections, while CHANGE... changes FILE: an I/O error (exit 5) naming it,
# nothing printed, and OUTPUT ("-": none) not written.
read_of_changed() {
  local file=$1 what=$2 output=$3 args=$4 rc=0
  shift 4
  [ "$output" = - ] || rm -f "$output"
  # shellcheck disable=SC2086 # ARGS is split on purpose
  SVODAG_CRASH_AT=svdag-validated:1:stop "$svodag" $args >"$work/changed.out" 2>"$work/changed.err" &
  pid=$!
  wait_stopped "$pid"
  "$@"
  kill -CONT "$pid"
  wait "$pid" || rc=$?
  pid=
  [ "$rc" = 5 ] || fail "svodag $args of a file $what exited $rc: $(cat "$work/changed.out" "$work/changed.err")"
  grep -q "$(basename "$file"): the file changed or shrank while being read" "$work/changed.err" ||
    fail "svodag $args of a file $what: $(cat "$work/changed.err")"
  [ ! -s "$work/changed.out" ] || fail "svodag $args printed from a file $what: $(cat "$work/changed.out")"
  [ "$output" = - ] || [ ! -e "$output" ] || fail "svodag $args wrote $output from a file $what"
}
# info_of_changed FILE WHAT CHANGE...: read_of_changed of `info FILE`.
info_of_changed() {
  local file=$1 what=$2
  shift 2
  read_of_changed "$file" "$what" - "info $file" "$@"
}
# A compact file cut short in place: no counts of the new bytes.
cp "$work/c48.svdag" "$work/cut.svdag"
info_of_changed "$work/cut.svdag" "cut short while read" truncate -s 4096 "$work/cut.svdag"
# info --expand past the memory this process may use, where a container's
# limit (/sys/fs/cgroup/memory.max) is below the machine's: refused (exit 2,
# the limit named) before anything is printed, where the expansion went by
# the machine's memory and would be killed; info without --expand reads the
# file in place under the same limit. The limit is a file of 4096 bytes
# mounted in a user namespace (unshare), where that can be done.
with_cgroup_limit() {
  unshare -rm sh -c 'mount -t tmpfs none /sys/fs/cgroup && echo "$0" >/sys/fs/cgroup/memory.max && exec "$@"' "$@"
}
if with_cgroup_limit 4096 true 2>/dev/null; then
  rc=0
  with_cgroup_limit 4096 "$svodag" info --expand "$work/c48.svdag" >"$work/limit.out" 2>"$work/limit.err" || rc=$?
  [ "$rc" = 2 ] || fail "info --expand past a cgroup's limit exited $rc: $(cat "$work/limit.err")"
  grep -q "c48.svdag: its plain DAG would hold more than 42 nodes, more than half of the memory limit of this cgroup" \
    "$work/limit.err" || fail "its message: $(cat "$work/limit.err")"
  [ ! -s "$work/limit.out" ] || fail "info --expand printed before its refusal: $(cat "$work/limit.out")"
  with_cgroup_limit 4096 "$svodag" info "$work/c48.svdag" | cmp - "$work/info48" ||
    fail "info in place under a cgroup's limit"
else
  echo "compact_cli_test: no user namespace here: the cgroup limit case was not run" >&2
fi
# A file rewritten in place after its validation with its size and
# modification time kept (touch -r, a coarse timestamp): info hashes
# the levels it counted again, an I/O error (exit 5) with nothing printed,
# of a compact file and of a plain one, where the counts of the new bytes
# were printed beside the old checksums with exit 0.
# rewrite_keeping_time FILE: all but its first and last 1000 bytes
# rewritten in place, its size and modification time kept.
rewrite_keeping_time() {
  local size
  size=$(stat -c %s "$1")
  touch -r "$1" "$work/same.time"
  head -c $((size - 2000)) /dev/urandom | dd of="$1" bs=1000 seek=1 conv=notrunc 2>/dev/null
  touch -r "$work/same.time" "$1"
  [ "$(stat -c %s "$1")" = "$size" ] || fail "the rewrite changed the size"
}
for kind in c48 plain; do
  cp "$work/$kind.svdag" "$work/same.svdag"
  info_of_changed "$work/same.svdag" "($kind) rewritten with its time kept" rewrite_keeping_time "$work/same.svdag"
done
# The copy is refused before it is made where the file alone passes --memory.
for command in stats export; do
  args=(stats "$work/c48.svdag" --memory 20K)
  [ "$command" = stats ] || args=(export --vdb "$work/c48.svdag" "$work/small.vdb" --memory 20K)
  rc=0
  "$svodag" "${args[@]}" >/dev/null 2>"$work/small.err" || rc=$?
  [ "$rc" = 2 ] || fail "$command past --memory exited $rc"
  grep -q "c48.svdag: $command (a copy of the file) would need about" "$work/small.err" ||
    fail "$command past --memory: $(cat "$work/small.err")"
done
# The copy's size is that of the file opened, not of its path looked at
# before: a file replaced by rename before the copy opens it (held at
# svdag-copy) is refused before its copy too, where main copied the larger
# file whole and only then refused what stats or export would need.
"$svodag" build "$mesh" -o "$work/large.svdag" --depth 11 2>/dev/null
for command in stats export; do
  cp "$work/c48.svdag" "$work/swapped.svdag"
  cp "$work/large.svdag" "$work/swap-in.svdag"
  rm -f "$work/swapped.vdb"
  args=(stats "$work/swapped.svdag" --memory 3M)
  [ "$command" = stats ] || args=(export --vdb "$work/swapped.svdag" "$work/swapped.vdb" --memory 3M)
  "$svodag" "${args[@]}" >/dev/null || fail "$command of the small file under --memory 3M"
  rm -f "$work/swapped.vdb"
  SVODAG_CRASH_AT=svdag-copy:1:stop "$svodag" "${args[@]}" >/dev/null 2>"$work/swapped.err" &
  pid=$!
  wait_stopped "$pid"
  mv "$work/swap-in.svdag" "$work/swapped.svdag"
  kill -CONT "$pid"
  rc=0
  wait "$pid" || rc=$?
  pid=
  [ "$rc" = 2 ] || fail "$command of a file replaced past --memory exited $rc: $(cat "$work/swapped.err")"
  grep -q "swapped.svdag: $command (a copy of the file) would need about 5.7 MB" "$work/swapped.err" ||
    fail "$command of a file replaced past --memory: $(cat "$work/swapped.err")"
  [ ! -e "$work/swapped.vdb" ] || fail "$command of a file replaced past --memory wrote its grid"
done
# stats measures a .vdb in the temporary folder: on a full one, an I/O
# error (exit 5) naming the file, and the file cut short removed (main
# left svodag-stats-PID.vdb behind). A tmpfs of 64 KiB mounted in a user
# namespace, where that can be done.
full_tmp() {
  unshare -rm sh -c 'mount -t tmpfs -o size=64k none "$0" && rc=0 && TMPDIR="$0" "$@" || rc=$?; echo "exit $rc"; ls -A "$0"' "$@"
}
mkdir -p "$work/full"
if full_tmp "$work/full" true >/dev/null 2>&1; then
  full_tmp "$work/full" "$svodag" stats "$work/large.svdag" >"$work/full.out" 2>"$work/full.err"
  # its exit, then what the folder holds after it: nothing
  [ "$(cat "$work/full.out")" = "exit 5" ] ||
    fail "stats on a full TMPDIR: $(cat "$work/full.out" "$work/full.err")"
  grep -q "full/svodag-stats-[0-9]*.vdb: cannot write the grid: No space left on device" "$work/full.err" ||
    fail "stats on a full TMPDIR: $(cat "$work/full.err")"
else
  echo "compact_cli_test: no user namespace here: the full TMPDIR case was not run" >&2
fi
# copy_unchanged KIND COMMAND ARGS...: `svodag ARGS` held after the
# validation of $work/same.svdag (of KIND), which is rewritten meanwhile
# with its time kept: exit 0, and printed what $work/COMMAND-before.out holds.
copy_unchanged() {
  local kind=$1 command=$2 rc=0
  shift 2
  SVODAG_CRASH_AT=svdag-validated:1:stop "$svodag" "$@" >"$work/$command-after.out" 2>"$work/copy.err" &
  pid=$!
  wait_stopped "$pid"
  rewrite_keeping_time "$work/same.svdag"
  kill -CONT "$pid"
  wait "$pid" || rc=$?
  pid=
  [ "$rc" = 0 ] || fail "$command of a file ($kind) rewritten after its validation exited $rc: $(cat "$work/copy.err")"
  cmp "$work/$command-before.out" "$work/$command-after.out" ||
    fail "$command of a file ($kind) rewritten after its validation: not what the validated bytes give"
}
# render traces the mapped levels in place: the same, no picture. stats
# and export --vdb walk the plain DAG without bounds on its references
# (main's stats of a plain file rewritten so: SIGSEGV), so they read a
# private copy: the file rewritten after its validation changes nothing
# in what they write.
for kind in c48 plain; do
  cp "$work/$kind.svdag" "$work/same.svdag"
  read_of_changed "$work/same.svdag" "($kind) rewritten with its time kept" "$work/same.png" \
    "render $work/same.svdag -o $work/same.png" rewrite_keeping_time "$work/same.svdag"
  for command in stats export; do
    cp "$work/$kind.svdag" "$work/same.svdag"
    rm -f "$work/same.vdb"
    args=(stats "$work/same.svdag" --json)
    [ "$command" = stats ] || args=(export --vdb "$work/same.svdag" "$work/same.vdb")
    "$svodag" "${args[@]}" >"$work/$command-before.out"
    [ "$command" = stats ] || mv "$work/same.vdb" "$work/before.vdb"
    copy_unchanged "$kind" "$command" "${args[@]}"
  done
  # The grids compared through import (a .vdb holds a random UUID): under one name
  rm -f "$work/back-after.svdag" "$work/back-before.svdag"
  "$svodag" import --vdb "$work/same.vdb" -o "$work/back-after.svdag" 2>/dev/null
  mv "$work/before.vdb" "$work/same.vdb"
  "$svodag" import --vdb "$work/same.vdb" -o "$work/back-before.svdag" 2>/dev/null
  cmp "$work/back-after.svdag" "$work/back-before.svdag" ||
    fail "export --vdb of a file ($kind) rewritten after its validation: not the validated voxels"
done
# verify and convert walk the plain DAG without bounds on its references
# too (main's verify and convert of a plain file rewritten so: SIGSEGV):
# from a private copy, the file rewritten after its validation changes
# nothing in what they print or write.
for kind in c48 plain; do
  for command in verify convert; do
    encoding=compact
    [ "$kind" = plain ] || encoding=plain
    cp "$work/$kind.svdag" "$work/same.svdag"
    rm -f "$work/conv.svdag" "$work/conv-before.svdag"
    args=(verify "$work/same.svdag")
    [ "$command" = verify ] || args=(convert "$work/same.svdag" -o "$work/conv.svdag" --encoding $encoding)
    "$svodag" "${args[@]}" >"$work/$command-before.out"
    [ "$command" = verify ] || mv "$work/conv.svdag" "$work/conv-before.svdag"
    copy_unchanged "$kind" "$command" "${args[@]}"
    [ "$command" = verify ] || cmp "$work/conv-before.svdag" "$work/conv.svdag" ||
      fail "convert of a file ($kind) rewritten after its validation: not the validated file's DAG"
  done
done
# info of a plain file is as it was: --expand changes nothing
cmp <("$svodag" info --expand "$work/plain.svdag") "$work/info-plain" || fail "info --expand of a plain file"

# build --encoding compact writes what convert writes (48 by default)
"$svodag" build "$mesh" -o "$work/built.svdag" --depth 8 --encoding compact
cmp "$work/built.svdag" "$work/c48.svdag" || fail "build --encoding compact differs from convert"
# compact -> compact under the other group
"$svodag" convert "$work/c48.svdag" -o "$work/c8again.svdag" --encoding compact --symmetry 8
cmp "$work/c8again.svdag" "$work/c8.svdag" || fail "48 -> 8 differs from plain -> 8"

# stats: the two compact rows, the same for the plain file and the compact one
"$svodag" stats "$work/plain.svdag" --json >"$work/plain.json"
"$svodag" stats "$work/c8.svdag" --json >"$work/c8.json"
python3 - "$work/plain.json" "$work/c8.json" "$(stat -c %s "$work/c48.svdag")" <<'PY' || fail "stats rows"
import json, sys
plain, compact = (json.load(open(p))["sizes"] for p in sys.argv[1:3])
assert 0 < plain["compact_full"]["bytes"] <= plain["compact_reflections"]["bytes"] < plain["mask_pointer_dag"]["bytes"], plain
# the standalone buffer is the file's levels plus its own table: within a kilobyte of the file
assert abs(plain["compact_full"]["bytes"] - int(sys.argv[3])) < 1024, (plain["compact_full"], sys.argv[3])
for key in plain:
    if key != "svdag_file":
        assert plain[key] == compact[key], key
PY

# render works on either encoding, and sees the same voxels
"$svodag" render "$work/plain.svdag" -o "$work/plain.png" --width 64 --height 64 2>/dev/null
"$svodag" render "$work/c48.svdag" -o "$work/c48.png" --width 64 --height 64 2>/dev/null
cmp "$work/plain.png" "$work/c48.png" || fail "the compact file renders differently"

# usage errors (exit 2)
[ "$(exit_of "$svodag" convert "$work/plain.svdag" -o "$work/x.svdag")" -eq 2 ] || fail "convert without --encoding"
grep -q -- "--encoding" "$work/err" || fail "the refusal does not name --encoding"
[ "$(exit_of "$svodag" convert "$mesh" -o "$work/x.ply" --encoding compact)" -eq 2 ] || fail "--encoding on a mesh"
[ "$(exit_of "$svodag" convert "$work/plain.svdag" -o "$work/x.svdag" --encoding compact --symmetry 7)" -eq 2 ] || fail "--symmetry 7"
[ "$(exit_of "$svodag" convert "$work/plain.svdag" -o "$work/c48.svdag" --encoding compact)" -eq 2 ] || fail "replaced without --force"

# a damaged compact file: exit 4, the file named
python3 - "$work/c48.svdag" "$work/bad.svdag" <<'PY'
import sys
data = bytearray(open(sys.argv[1], "rb").read())
data[len(data) // 2] ^= 0x10
open(sys.argv[2], "wb").write(data)
PY
[ "$(exit_of "$svodag" verify "$work/bad.svdag")" -eq 4 ] || fail "a damaged compact file was not refused with exit 4"
grep -q "bad.svdag: " "$work/err" || fail "the error does not name the file"
[ "$(exit_of "$svodag" convert "$work/bad.svdag" -o "$work/y.svdag" --encoding plain)" -eq 4 ] || fail "convert of a damaged file"
[ ! -e "$work/y.svdag" ] || fail "a damaged input left an output"
# A mesh with colour: the compact build keeps it (docs/format.md, section
# 16), the bytes of the plain build converted; --no-colour builds without.
coloured=$(dirname "$0")/data/avocado_lite.ply
"$svodag" build "$coloured" -o "$work/cp.svdag" --depth 6 --progress none 2>/dev/null
"$svodag" convert "$work/cp.svdag" -o "$work/cc-convert.svdag" --encoding compact
"$svodag" build "$coloured" -o "$work/c.svdag" --depth 6 --encoding compact --progress none 2>/dev/null ||
  fail "the coloured compact build failed"
cmp -s "$work/c.svdag" "$work/cc-convert.svdag" || fail "the coloured compact build is not convert's bytes"
"$svodag" verify "$work/c.svdag" | grep -q "cube transforms, colour lossless in" || fail "the compact build has no colour"
"$svodag" build "$coloured" -o "$work/n.svdag" --depth 6 --encoding compact --no-colour --progress none 2>/dev/null ||
  fail "--no-colour did not build the compact file"
"$svodag" verify "$work/n.svdag" | grep -q colour && fail "--no-colour wrote colour"
echo "compact_cli_test: ok"
