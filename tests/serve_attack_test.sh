#!/usr/bin/env bash
# svodag-serve under a second round of hostile tests (the first is in
# serve_files_test.sh, serve_http_test.sh and serve_hostile_dag_test.sh):
#   - a DAG changed in place while its preview is rendered (the server held
#     at the crash point preview-render) never leaves a picture of the new
#     bytes cached under the old file's checksum;
#   - builds waiting to run are bounded by --max-queued: one more is refused
#     503 before its upload is stored (uploads of waiting builds would
#     otherwise fill the disk);
#   - a bare CR in a header value, and a second Range, are refused 400 and
#     the connection closed: "Host: x\rContent-Length: 5" is one field to
#     libmicrohttpd and two to a proxy that ends lines at a bare CR; an
#     If-None-Match over several lines is one list; a chunked upload is
#     not read on past --max-upload;
#   - a server killed while a failed job cleans up (crash point job-finish)
#     keeps the job's end: after a restart it is failed with its own error,
#     not run again without its upload, and its files are gone;
#   - a preview costs what its picture needs, not what the DAG holds: a
#     depth-21 DAG of 2^57 scattered voxels (1.7 KB) is traced no deeper
#     than a pixel (its rays take a few steps each, not 90);
#   tests/serve_attack_test.sh SVODAG SVODAG_SERVE MESH MAKE_LATTICE_DAG
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
make_lattice=$4
source "$(dirname "$0")/test_lib.sh"

root=$work/root
mkdir -p "$root"
"$svodag" build "$mesh" -o "$work/six.svdag" --depth 6 2>/dev/null
"$svodag" build "$mesh" -o "$work/seven.svdag" --depth 7 2>/dev/null
cp "$work/six.svdag" "$root/a.svdag"
cp "$work/seven.svdag" "$root/b.svdag"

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

# --- the queue of waiting builds is bounded --------------------------------
# Builds stop at their first tile: one runs (held), one waits, the next is
# refused before its body is stored, and a cancel makes room again.
upload() { code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$mesh"; }
job_id() { sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body"; }
# A root of its own: the servers after this one resume none of its builds.
mkdir -p "$work/queue"
SVODAG_CRASH_AT=tile-built:1:stop start_server --root "$work/queue" --max-builds 1 --max-queued 1 --build-threads 1
[ "$(upload)" = 202 ] || fail "the first build was not accepted: $(cat "$work/body")"
running=$(job_id)
wait_held "$running" "$work/queue"
[ "$(upload)" = 202 ] || fail "the second build was not queued: $(cat "$work/body")"
waiting=$(job_id)
status=$(upload)
[ "$status" = 503 ] || fail "a build past --max-queued: status $status, expected 503: $(cat "$work/body")"
grep -q "max-queued" "$work/body" || fail "the 503 does not name the limit: $(cat "$work/body")"
[ -n "$(header Retry-After)" ] || fail "the 503 has no Retry-After"
uploads=$(ls -A "$work/queue/.uploads" | wc -l)
[ "$uploads" = 2 ] || fail "$uploads uploads stored, expected 2 (the refused one kept): $(ls -A "$work/queue/.uploads")"
expect 200 DELETE "/v1/builds/$waiting"
# An upload still arriving holds the place it will take: a client with
# many connections cannot store more uploads than the queue holds.
python3 - "$port" <<'PY' &
import socket, sys
s = socket.create_connection(("127.0.0.1", int(sys.argv[1])))
s.sendall(b"POST /v1/builds?format=ply&depth=6 HTTP/1.1\r\nHost: x\r\nContent-Length: 100000\r\n\r\nply\n")
s.recv(1)  # held open until killed
PY
holder=$!
uploads_are() { [ "$(ls -A "$work/queue/.uploads" | wc -l)" = "$1" ]; }
wait_until "the arriving upload was never stored" uploads_are 2
status=$(upload)
[ "$status" = 503 ] || fail "a build while one upload arrives and --max-queued is 1: status $status, expected 503"
kill "$holder"
wait "$holder" || true
wait_until "the abandoned upload was never removed" uploads_are 1
[ "$(upload)" = 202 ] || fail "no room after a waiting build was cancelled and an upload abandoned: $(cat "$work/body")"
stop_server

# --- header values a proxy reads otherwise ----------------------------------
cp "$work/six.svdag" "$root/a.svdag"
start_server --root "$root" --max-upload 64K
# raw REQUEST: the status lines of the answers, until the server closes
raw() {
  python3 - "$port" "$1" <<'PY'
import socket, sys
s = socket.create_connection(("127.0.0.1", int(sys.argv[1])))
s.settimeout(5)
s.sendall(sys.argv[2].encode("latin-1").decode("unicode_escape").encode("latin-1"))
out, left_open = b"", ""
while True:
    try:
        d = s.recv(65536)
    except socket.timeout:
        left_open = " (left open)"
        break
    if not d:
        break
    out += d
print(" ".join(l.split(b" ")[1].decode() for l in out.split(b"\r\n") if l.startswith(b"HTTP/1.1 ")) + left_open)
PY
}
for request in 'GET /v1/dags/a HTTP/1.1\r\nHost: x\rContent-Length: 5\r\n\r\nGET /healthz HTTP/1.1\r\nHost: x\r\n\r\n' \
  'GET /v1/dags/a HTTP/1.1\r\nHost: x\r\nRange: bytes=0-0\r\nRange: bytes=1-1\r\n\r\nGET /healthz HTTP/1.1\r\nHost: x\r\n\r\n'; do
  got=$(raw "$request")
  [ "$got" = 400 ] || fail "request $request: answers $got, expected 400 and the connection closed"
done
# If-None-Match is a list: its lines are one list (RFC 9110 §5.3), the
# matching tag may be in the second.
etag=$(sed -n 's/.*"checksum":"\([0-9a-f]*\)".*/\1/p' <(curl -s "$base/v1/dags/a/meta"))
got=$(raw 'GET /v1/dags/a HTTP/1.1\r\nHost: x\r\nIf-None-Match: "other"\r\nIf-None-Match: "'"$etag"'"\r\nConnection: close\r\n\r\n')
[ "$got" = 304 ] || fail "If-None-Match over two lines, the second matching: $got, expected 304"
# A chunked upload declares no length: past --max-upload the server stops
# reading it (it answers 413 or closes), it does not read on to the end.
python3 - "$port" <<'PY' || fail "the server read a chunked upload on far past --max-upload"
import socket, sys
s = socket.create_connection(("127.0.0.1", int(sys.argv[1])))
s.settimeout(10)
chunk = b"10000\r\n" + b"a" * 0x10000 + b"\r\n"
try:
    s.sendall(b"POST /v1/builds?format=ply HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n")
    for _ in range(1024):  # 64 MiB, 1024 times the limit
        s.sendall(chunk)
except (BrokenPipeError, ConnectionResetError):
    sys.exit(0)
sys.exit(0 if s.recv(65536).startswith(b"HTTP/1.1 413") else 1)
PY
uploads_empty "the refused chunked upload was kept"
stop_server

# --- a job's end survives a server killed while it cleans up ---------------
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n' >"$work/broken.ply"
# A root of its own: no job of the sections above may end first.
mkdir -p "$work/jobs"
SVODAG_CRASH_AT=job-finish:1 start_server --root "$work/jobs"
status=$(code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$work/broken.ply")
[ "$status" = 202 ] || fail "the broken upload was not accepted: $status $(cat "$work/body")"
broken=$(job_id)
wait "$pid" && fail "the server was not killed at job-finish"
pid=
start_server --root "$work/jobs"
wait_for "$broken" failed  # after the restart
grep -q 'upload.ply' "$work/body" || fail "the job's error does not name its input: $(cat "$work/body")"
grep -qi 'no such file\|cannot open' "$work/body" && fail "the job ran again without its upload: $(cat "$work/body")"
[ -z "$(ls -A "$work/jobs/.uploads" "$work/jobs/.work" 2>/dev/null | grep -v ':$' | grep -v '^$')" ] || fail "debris after the restart: $(ls -AR "$work/jobs/.uploads" "$work/jobs/.work")"
stop_server

# --- a preview's cost is the picture's --------------------------------------
# dust.svdag (1.7 KB): depth 21, every interior node has all 8 children (the
# same node), the leaf one voxel: 2^57 voxels, 1 in 64, everywhere.
"$make_lattice" "$work/dust.svdag" 21 1
cp "$work/dust.svdag" "$root/dust.svdag"
start_server --root "$root"
expect 200 GET "/v1/dags/dust/preview.png?width=64&height=64"
expect 200 GET /metrics
rays=$(sed -n 's/^svodag_preview_rays_total \([0-9]*\)$/\1/p' "$work/body")
steps=$(sed -n 's/^svodag_preview_steps_total \([0-9]*\)$/\1/p' "$work/body")
[ "$rays" = 4096 ] || fail "a 64x64 preview traced ${rays:-no} rays, expected 4096"
# Traced to the voxels, each ray takes 90 steps; no deeper than a pixel, 4.
[ "$steps" -le $((rays * 8)) ] || fail "a 64x64 preview of dust.svdag took $steps steps for $rays rays (more than 8 a ray)"
stop_server

echo "serve_attack_test: ok"
