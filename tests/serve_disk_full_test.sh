#!/usr/bin/env bash
# svodag-serve on a root whose file system fills (a small tmpfs of its
# own; without mount rights the test is skipped, exit 77):
#   - uploads held mid-body while the disk fills are answered 507 with the
#     reason, and leave nothing in ROOT/.uploads; one held beside them and
#     sent whole once there is room again is built as svodag builds it;
#   - an upload cut off mid-body leaves nothing;
#   - an archive that fits the disk but whose unpacked members do not (the
#     archive and its members both on the disk) is 507 naming the member,
#     its folder gone, while a running build held at a crash point goes on
#     to its DAG;
#   - an upload that fits the disk to its last page, leaving no room for
#     the job's record, is 507, its folder gone;
#   - a build whose output write finds the disk full fails with the build's
#     message, leaves no partial file and no work directory;
#   - a job whose end cannot be recorded (the server held at job-ended
#     while the disk fills) stays "running" while the server answers, and
#     is recorded done, its DAG whole, once there is room (it was recorded
#     failed, "jobs database: database or disk is full", or killed the
#     server);
#   - slow clients holding every upload slot are 503 for others until
#     --request-timeout closes them; two archives of the same member names
#     build side by side;
#   - a server killed while an upload arrives removes it when it starts again.
# Every client and build is held at a known point: a raw client sends half
# its body and waits for the test, a build stops at SVODAG_CRASH_AT.
#   tests/serve_disk_full_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
name=serve_disk_full_test
source "$(dirname "$0")/serve_lib.sh"
root=$work/root
mkdir -p "$root"
if ! mount -t tmpfs -o size=64m tmpfs "$root" 2>/dev/null; then
  echo "$name: SKIP: cannot mount a tmpfs here (needs root)"
  exit 77
fi
trap 'cleanup_all' EXIT
cleanup_all() {
  if [ -n "$pid" ]; then kill -9 "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; fi
  pid=
  umount -l "$root" 2>/dev/null || true
  cleanup
}
size=$(stat -c %s "$mesh")
half=$((size / 2))
# The reference: svodag build of the same file under an upload's name (upload.FORMAT).
mkdir -p "$work/ref"
cp "$mesh" "$work/ref/upload.ply"
"$svodag" build "$work/ref/upload.ply" --depth 6 --progress none -o "$work/reference.svdag" 2>/dev/null

serve_here() { start_server --root "$root" --max-upload 4M --build-threads 1 "$@"; }
job_of() { sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$1"; }
wait_for() { # wait_for ID STATE: the job's status in $work/body
  for _ in $(seq 3000); do
    [ "$(code GET "/v1/builds/$1")" = 200 ] || fail "GET /v1/builds/$1: $(cat "$work/body")"
    grep -q "\"state\":\"$2\"" "$work/body" && return 0
    grep -q '"state":"\(failed\|done\|cancelled\)"' "$work/body" && fail "build $1: $(cat "$work/body"), expected $2"
    sleep 0.1
  done
  fail "build $1 never reached $2: $(cat "$work/body")"
}
uploads_empty() {
  for _ in $(seq 3000); do [ -z "$(ls -A "$root/.uploads")" ] && return 0; sleep 0.1; done
  fail "$1: left in .uploads: $(ls -A "$root/.uploads")"
}
# held_build: an upload of the mesh whose build the server's SVODAG_CRASH_AT
# stops; its job in $held_job, the build's pid in $build_pid.
held_build() {
  [ "$(code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$mesh")" = 202 ] ||
    fail "the build to hold: $(cat "$work/body")"
  held_job=$(job_of "$work/body")
  wait_for "$held_job" running
  build_pid=$(server_child)
  wait_stopped "$build_pid"
}
# fill: the root's file system full to its last byte (a file of zeros).
fill() { cat /dev/zero >"$root/filler" 2>/dev/null || true; }
unfill() { rm -f "$root/filler"; }
# Raw clients on descriptors 10, 11, ...: open_upload FD QUERY FILE sends the
# request and the first half of FILE, and returns once the server stored it.
open_upload() {
  local fd=$1 query=$2 file=$3
  local length
  length=$(stat -c %s "$file")
  eval "exec $fd<>/dev/tcp/127.0.0.1/$port"
  printf 'POST /v1/builds?%s HTTP/1.1\r\nHost: t\r\nConnection: close\r\nContent-Type: application/octet-stream\r\nContent-Length: %d\r\n\r\n' \
    "$query" "$length" >&"$fd"
  local before
  before=$(ls "$root/.uploads" | wc -l)
  head -c $((length / 2)) "$file" >&"$fd"
  # Until a new upload file holds the half.
  for _ in $(seq 3000); do
    local stored
    stored=$(find "$root/.uploads" -maxdepth 1 -type f -size "$((length / 2))c" | wc -l)
    [ "$stored" -gt "$((${#held[@]}))" ] && { held+=("$fd"); return 0; }
    sleep 0.1
  done
  fail "the server never stored the first half of an upload"
}
held=()
# finish_upload FD FILE: the rest of the body; the answer's status line and body in $work/answer
finish_upload() {
  local fd=$1 file=$2
  local length
  length=$(stat -c %s "$file")
  tail -c +$((length / 2 + 1)) "$file" >&"$fd" 2>/dev/null || true
  timeout 60 cat <&"$fd" >"$work/answer" || true
  eval "exec $fd<&-"
}
status_of() { head -1 "$work/answer" | cut -d' ' -f2; }

# --- uploads held mid-body while the disk fills ---------------------------------------
serve_here
held=()
open_upload 10 "format=ply&depth=6" "$mesh"
open_upload 11 "format=ply&depth=6" "$mesh"
open_upload 12 "format=ply&depth=6" "$mesh"
for fd in 11 12; do
  fill  # again: the upload refused before freed its half
  finish_upload "$fd" "$mesh"
  [ "$(status_of)" = 507 ] || fail "an upload on a full disk: $(cat "$work/answer")"
  grep -q "cannot store the upload" "$work/answer" || fail "its reason: $(cat "$work/answer")"
done
[ "$(ls "$root/.uploads" | wc -l)" = 1 ] || fail "after the refused uploads, .uploads holds: $(ls -A "$root/.uploads")"
unfill
# The one still arriving is whole and built.
finish_upload 10 "$mesh"
[ "$(status_of)" = 202 ] || fail "the upload held through the full disk: $(cat "$work/answer")"
first=$(job_of "$work/answer")
wait_for "$first" done
[ "$(code GET "/v1/dags/$first")" = 200 ] && cmp -s "$work/body" "$work/reference.svdag" ||
  fail "the upload that arrived whole was not built as svodag builds it"
uploads_empty "the finished job"

# --- an upload cut off mid-body ----------------------------------------------------------
held=()
open_upload 10 "format=ply&depth=6" "$mesh"
exec 10<&-
uploads_empty "an upload cut off"
[ "$(code GET /v1/dags)" = 200 ] || fail "the server stopped answering"
stop_server

# --- an archive whose members do not fit beside it, a build held meanwhile -----------
python3 - "$work" "$mesh" <<'PY'
import sys, tarfile
work, mesh = sys.argv[1], sys.argv[2]
with tarfile.open(work + "/two.tar", "w") as t:
    t.add(mesh, "a.ply")
    t.add(mesh, "b.bin")
PY
SVODAG_CRASH_AT=tile-built:1:stop serve_here
held_build
running=$held_job
tarsize=$(stat -c %s "$work/two.tar")
fill
rm -f "$root/filler"
# Room for the archive and half its members.
head -c $(( $(df --output=avail -B1 "$root" | tail -1) - tarsize - tarsize / 2 )) /dev/zero >"$root/filler"
[ "$(code POST "/v1/builds?format=tar&mesh=a.ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$work/two.tar")" = 507 ] ||
  fail "an archive whose members overfill the disk: $(cat "$work/body")"
grep -q 'archive member \\"[ab]\.[a-z]*\\": cannot store it' "$work/body" || fail "its reason: $(cat "$work/body")"
[ "$(ls "$root/.uploads" | wc -l)" = 1 ] || fail "after the refused archive, .uploads holds: $(ls -A "$root/.uploads")"
unfill
kill -CONT "$build_pid"
wait_for "$running" done
uploads_empty "the held build"

# --- an upload that leaves no room for the job's record ------------------------------
fill
rm -f "$root/filler"
pages=$(( (size + 4095) / 4096 * 4096 ))
head -c $(( $(df --output=avail -B1 "$root" | tail -1) - pages )) /dev/zero >"$root/filler"
st=$(code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$mesh")
[ "$st" = 507 ] || fail "an upload that filled the disk to its last page: $st $(cat "$work/body")"
uploads_empty "an upload with no room for its record"
unfill
stop_server

# --- a build whose output write finds the disk full -----------------------------------
SVODAG_CRASH_AT=write-section:1:stop serve_here
held_build
full=$held_job
fill
kill -CONT "$build_pid"
wait_for "$full" failed
grep -q "disk is full\|bytes left on the file system" "$work/body" || fail "the failed build's error: $(cat "$work/body")"
ls "$root" | grep -q "$full" && fail "a partial output is left: $(ls "$root")"
unfill
uploads_empty "the failed build"
[ -z "$(ls -A "$root/.work")" ] || fail "its work directory is left: $(ls -A "$root/.work")"
stop_server

# --- a build that ends on a full disk: its end cannot be recorded yet -----------------
# The server is held where a job's end is recorded (job-ended), the disk is
# filled, and the server let go: the record fails (SQLITE_FULL), which threw
# out of the worker and killed the server. It must go on answering, hold the
# job "running" until there is room, then record it done, its DAG whole.
SVODAG_CRASH_AT=job-ended:1:stop serve_here
[ "$(code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$mesh")" = 202 ] ||
  fail "the build to end on a full disk: $(cat "$work/body")"
late=$(job_of "$work/body")
wait_stopped "$pid"
fill
kill -CONT "$pid"
[ "$(code GET "/v1/builds/$late")" = 200 ] || fail "the server stopped answering after a build ended on a full disk"
grep -q '"state":"running"' "$work/body" || fail "a job whose end is not recorded: $(cat "$work/body")"
for _ in $(seq 3000); do grep -q "its end is not recorded yet" "$work/serve.err" && break; sleep 0.1; done
grep -q "its end is not recorded yet" "$work/serve.err" || fail "the server did not say why"
unfill
wait_for "$late" done
[ "$(code GET "/v1/dags/$late")" = 200 ] && cmp -s "$work/body" "$work/reference.svdag" ||
  fail "the build that ended on a full disk lost its DAG"
stop_server

# --- slow clients holding every upload slot ---------------------------------------------
# Each upload arriving holds a place in --max-queued: two clients that send
# half a body and stop hold both, so a third is 503 at once; the watchdog
# closes them at --request-timeout, their halves go, and builds are taken again.
serve_here --max-queued 2 --header-timeout 1 --request-timeout 2
held=()
open_upload 10 "format=ply&depth=6" "$mesh"
open_upload 11 "format=ply&depth=6" "$mesh"
[ "$(code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$mesh")" = 503 ] ||
  fail "a build while slow clients hold every slot: $(cat "$work/body")"
grep -q "too many builds are waiting" "$work/body" || fail "its reason: $(cat "$work/body")"
uploads_empty "the slow clients closed by the watchdog"
exec 10<&- 11<&-
# Two archives of the same member names, each in a folder of its own.
for n in 1 2; do
  [ "$(code POST "/v1/builds?format=tar&mesh=a.ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$work/two.tar")" = 202 ] ||
    fail "archive $n of the same names: $(cat "$work/body")"
  same[$n]=$(job_of "$work/body")
done
for n in 1 2; do wait_for "${same[$n]}" done; done
uploads_empty "two archives of the same names"
stop_server

# --- a server killed while an upload arrives ------------------------------------------
serve_here
held=()
open_upload 10 "format=ply&depth=6" "$mesh"
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
pid=
exec 10<&-
serve_here
uploads_empty "a server started again"
stop_server
echo "$name: ok"
