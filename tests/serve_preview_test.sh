#!/usr/bin/env bash
# svodag-serve renders previews in a child process (svodag-render preview):
# a DAG rewritten in place under the trace, with the same size and child
# references that lead nowhere, fails that preview 500 and the server goes
# on; so does a renderer killed, one past --preview-time-limit and one past
# --preview-memory. Each child is held at its crash point preview-traced
# (after validation, before the trace) with SVODAG_CRASH_AT, which it
# inherits from the server. The same rewrite under `svodag render` (held
# after validation) is an I/O error naming the file, not a crash, in either layout and
# with colour too.
#   tests/serve_preview_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"

# hostile FILE: every child reference of every interior level set to
# 0xFFFFFFFF in place (same inode, same size; checksums left as they were)
hostile() {
  python3 - "$1" <<'PY'
import struct, sys
with open(sys.argv[1], "r+b") as f:
    data = bytearray(f.read())
    depth, count = struct.unpack_from("<II", data, 12)
    for i in range(count):
        kind, level, offset, length, items = struct.unpack_from("<IIQQQ", data, 80 + 40 * i)
        if kind != 1:
            continue
        at, end = offset, offset + length
        while at < end:
            children = bin(struct.unpack_from("<I", data, at)[0] & 0xFF).count("1")
            for k in range(children):
                struct.pack_into("<I", data, at + 4 * (1 + k), 0xFFFFFFFF)
            at += 4 * (1 + children)
    f.seek(0)
    f.write(data)
PY
}
# preview ID WIDTH: the DAGs here are copies (one checksum): each case asks
# for a width of its own, so that none is answered from the cache
preview() { echo "/v1/dags/$1/preview.png?width=$2&height=64"; }
alive() { # the server still lists and serves the DAGs
  kill -0 "$pid" || fail "the server died"
  wait_validated
  grep -q '"id":"keep"' "$work/body" || fail "the listing lacks keep: $(cat "$work/body")"
  expect 200 GET /v1/dags/keep
  cmp -s "$work/body" "$root/keep.svdag" || fail "keep is not served whole"
}
no_server_path() { ! grep -q "$root" "$work/body" || fail "the error names a server path: $(cat "$work/body")"; }

root=$work/root
mkdir -p "$root"
"$svodag" build "$mesh" -o "$root/keep.svdag" --depth 7 2>/dev/null
cp "$root/keep.svdag" "$root/moved.svdag"
cp "$root/keep.svdag" "$root/killed.svdag"
cp "$root/keep.svdag" "$root/slow.svdag"
cp "$root/keep.svdag" "$root/big.svdag"

# --- rewritten in place under the trace: 500, and the server goes on ---------
SVODAG_CRASH_AT=preview-traced:1:stop start_server --root "$root"
code GET "$(preview moved 64)" >"$work/held-status" &
fetcher=$!
child=$(server_child "$fetcher")
wait_stopped "$child"
hostile "$root/moved.svdag"
kill -CONT "$child"
wait "$fetcher"
status=$(cat "$work/held-status")
[ "$status" = 500 ] || fail "a preview whose DAG was rewritten under the trace: status $status, expected 500: $(cat "$work/body")"
grep -q "moved.svdag: the file changed or shrank while being read" "$work/body" || fail "its message: $(cat "$work/body")"
no_server_path
alive
# Another DAG's preview on the same server (its renderer held and let go).
code GET "$(preview keep 65)" >"$work/held-status" &
fetcher=$!
child=$(server_child "$fetcher")
wait_stopped "$child"
kill -CONT "$child"
wait "$fetcher"
[ "$(cat "$work/held-status")" = 200 ] || fail "another DAG's preview: $(cat "$work/held-status") $(cat "$work/body")"
stop_server

# --- the renderer killed: 500 with its signal, and the server goes on ---------
SVODAG_CRASH_AT=preview-traced:1:kill start_server --root "$root"
expect 500 GET "$(preview killed 66)"
grep -q '"preview: the renderer failed (signal 9)"' "$work/body" || fail "a killed renderer's message: $(cat "$work/body")"
no_server_path
alive
stop_server

# --- the renderer held past --preview-time-limit: killed, 500 ------------------
SVODAG_CRASH_AT=preview-traced:1:stop start_server --root "$root" --preview-time-limit 1
expect 500 GET "$(preview slow 67)"
grep -q "the renderer failed (signal 9: past the preview time limit of 1 s)" "$work/body" || fail "a slow renderer's message: $(cat "$work/body")"
alive
stop_server

# --- the renderer bounded by --preview-memory: 500 -----------------------------
start_server --root "$root" --preview-memory 1M
expect 500 GET "$(preview big 68)"
grep -q '"preview: the renderer failed' "$work/body" || fail "a renderer out of memory: $(cat "$work/body")"
alive
# Only the one picture rendered whole: no temporary left by the others.
! ls -A "$root/.svodag-serve/previews" | grep -Evq '^[0-9a-f]{16}-65x64-35-20[.]png$' ||
  fail "the previews kept: $(ls -A "$root/.svodag-serve/previews")"
stop_server

# --- svodag render: the same rewrite after validation is an I/O error ---------
# rewritten_under_render NAME WHAT [RENDER ARGS...]: `svodag render` of
# $work/NAME.svdag held after validation, the file made hostile, then let go:
# exit 5 naming the file, no picture
rewritten_under_render() {
  local name=$1 what=$2
  shift 2
  rm -f "$work/$name.png"
  SVODAG_CRASH_AT=svdag-validated:1:stop "$svodag" render "$work/$name.svdag" -o "$work/$name.png" --width 64 --height 64 "$@" 2>"$work/render.err" &
  local cli=$!
  wait_stopped "$cli"
  hostile "$work/$name.svdag"
  kill -CONT "$cli"
  local rc=0
  wait "$cli" || rc=$?
  [ "$rc" = 5 ] || fail "svodag render of $what rewritten under it exited $rc, expected 5: $(cat "$work/render.err")"
  grep -q "$name.svdag: the file changed or shrank while being read" "$work/render.err" || fail "its message: $(cat "$work/render.err")"
  [ ! -e "$work/$name.png" ] || fail "a picture was written from $what changed under it"
}
cp "$root/keep.svdag" "$work/cli.svdag"
rewritten_under_render cli "a DAG"
# the tracing layout's copy and its slabs walk the rewritten DAG too (they read every
# reference unchecked: a segmentation fault)
cp "$root/keep.svdag" "$work/cli.svdag"
rewritten_under_render cli "a DAG (--layout tracing)" --layout tracing
# with colour: the colour lookups walk the rewritten DAG too
"$svodag" build "$(dirname "$0")/data/avocado_lite.ply" -o "$work/colour.svdag" --depth 6 >/dev/null
rewritten_under_render colour "a coloured DAG"
echo "$test_name: ok"
