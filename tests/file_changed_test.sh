#!/usr/bin/env bash
# A file truncated in place (same inode, as `cp new old` or `rsync --inplace`
# do) while svodag has it mapped: the reader fails with an I/O error naming
# the file, and nothing else dies. Each process is held at a known point
# with SVODAG_CRASH_AT=NAME:N:stop (core/crash_point.h), the file is cut short, and the
# process is let go.
#   tests/file_changed_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"
# --- the build: the mesh cut short while the scan reads it ---------------------------
cp "$mesh" "$work/scan.ply"
SVODAG_CRASH_AT=file-mapped:1:stop "$svodag" build "$work/scan.ply" -o "$work/out.svdag" --depth 7 2>"$work/build.err" &
pid=$!
wait_stopped "$pid"
truncate -s 1000 "$work/scan.ply"
kill -CONT "$pid"
rc=0
wait "$pid" || rc=$?
pid=
[ "$rc" = 5 ] || fail "the build exited $rc, expected 5 (I/O error): $(cat "$work/build.err")"
grep -q "scan.ply: the file changed or shrank while being read" "$work/build.err" ||
  fail "the build's message: $(cat "$work/build.err")"
[ ! -e "$work/out.svdag" ] || fail "an output was written from a changed input"

# --- the server: a DAG cut short while it is validated, and while it is traced ---------
root=$work/root
mkdir -p "$root"
"$svodag" build "$mesh" -o "$root/keep.svdag" --depth 7 2>/dev/null
cp "$root/keep.svdag" "$work/cut.svdag" # into the root once the server has validated the others
cp "$root/keep.svdag" "$root/traced.svdag"
# A server on $root whose first pass at STOP_AT (NAME:N) stops it or its child.
start_held() { SVODAG_CRASH_AT=$1:stop start_server --root "$root" --timeout 5; }
status() { curl -s -o "$work/body" -w '%{http_code}' "$base$1"; }

# held_request STOP_AT PATH FILE [renderer]: GET PATH on a server held at
# STOP_AT (or its preview's renderer, a child, held there), FILE cut short
# meanwhile; the request must fail with 500 and say why. $arrive, when set,
# runs once the server has validated the DAGs it found at start.
held_request() {
  start_held "$1"
  if [ -n "${arrive:-}" ]; then
    wait_validated
    eval "$arrive"
  fi
  status "$2" >"$work/code" &
  local curl_pid=$! held=$pid
  if [ "${4:-}" = renderer ]; then
    held=$(server_child "$curl_pid")
  fi
  wait_stopped "$held"
  truncate -s 4096 "$3"
  kill -CONT "$held"
  wait "$curl_pid"
  [ "$(cat "$work/code")" = 500 ] || fail "GET $2 with $3 cut short: $(cat "$work/code") $(cat "$work/body")"
  grep -q "the file changed or shrank while being read" "$work/body" || fail "its message: $(cat "$work/body")"
}

# Validation: the server validates keep and traced at start (mappings 1
# and 2); then cut.svdag arrives, and the third mapping is its own, for GET
# /v1/dags/cut, which waits for that validation (the request asks first).
arrive='mv "$work/cut.svdag" "$root/cut.svdag"' held_request file-mapped:3 /v1/dags/cut "$root/cut.svdag"
[ "$(status /v1/dags)" = 200 ] || fail "the listing after it: $(cat "$work/body")"
grep -q '"id":"keep"' "$work/body" || fail "the listing lacks the whole DAG: $(cat "$work/body")"
[ "$(status /v1/dags/keep)" = 200 ] && cmp -s "$work/body" "$root/keep.svdag" || fail "another DAG is not served"
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
pid=

# Tracing: the preview's renderer (a child of the server) validates the
# file again; held after that, at preview-traced, the file is cut short
# before it is traced.
held_request preview-traced:1 /v1/dags/traced/preview.png "$root/traced.svdag" renderer
[ "$(status /v1/dags)" = 200 ] || fail "the listing after the preview: $(cat "$work/body")"
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
start_held none:1
[ "$(status /v1/dags/keep/preview.png)" = 200 ] || fail "another DAG's preview: $(cat "$work/body")"
kill -0 "$pid" || fail "the server died"
echo "file_changed_test: ok"
