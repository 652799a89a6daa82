#!/usr/bin/env bash
# svodag-serve under a second round of hostile tests (the first is in
# serve_files_test.sh, serve_http_test.sh and serve_hostile_dag_test.sh):
#   - a DAG changed in place while its preview is rendered (the server held
#     at the crash point preview-render) never leaves a picture of the new
#     bytes cached under the old file's checksum;
#   tests/serve_attack_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
name=serve_attack_test
source "$(dirname "$0")/serve_lib.sh"

root=$work/root
mkdir -p "$root"
"$svodag" build "$mesh" -o "$work/six.svdag" --depth 6 2>/dev/null
"$svodag" build "$mesh" -o "$work/seven.svdag" --depth 7 2>/dev/null
cp "$work/six.svdag" "$root/a.svdag"
cp "$work/seven.svdag" "$root/b.svdag"

# wait_stopped PID: until the process is stopped (SIGSTOP at a crash point)
wait_stopped() {
  for _ in $(seq 300); do
    [[ "$(ps -o stat= -p "$1" 2>/dev/null)" == T* ]] && return 0
    sleep 0.1
  done
  fail "process $1 never stopped at its crash point"
}

# --- a preview's DAG changed in place while it renders -----------------------
# The first render (b) runs through; the second (a) stops before it reads
# the file, a's bytes become b's in place (same inode), and it goes on.
SVODAG_CRASH_AT=preview-render:2:stop start_server --root "$root"
preview="/v1/dags/ID/preview.png?width=48&height=48"
expect 200 GET "${preview/ID/b}"
cp "$work/body" "$work/picture-b"
code GET "${preview/ID/a}" >"$work/held-status" &
fetcher=$!
wait_stopped "$pid"
cat "$work/seven.svdag" >"$root/a.svdag"  # in place: the inode the server holds
kill -CONT "$pid"
wait "$fetcher"
status=$(cat "$work/held-status")
[ "$status" = 503 ] || fail "a preview of a DAG changed while it rendered: status $status, expected 503"
grep -q "changed while" "$work/body" || fail "the 503 does not say why: $(cat "$work/body")"
# a is put back in place: its picture is its own, not b's.
cat "$work/six.svdag" >"$root/a.svdag"
expect 200 GET "${preview/ID/a}"
cmp -s "$work/body" "$work/picture-b" && fail "the preview of a is the picture of b (cached under a's checksum)"
stop_server

echo "serve_attack_test: ok"
