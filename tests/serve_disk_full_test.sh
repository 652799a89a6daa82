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
#   - a job whose end cannot be recorded (the server held at job-ended
#     while the disk fills) stays "running" while the server answers, and
#     is recorded done, its DAG whole, once there is room (it was recorded
#     failed, "jobs database: database or disk is full", or killed the
#     server);
#   - slow clients holding every upload slot are 503 for others until
#     --request-timeout closes them; two archives of the same member names
#     build side by side;
#   - builds that run out of disk (among their tiles, at their output write,
#     two at once) wait for disk, their work kept, across a restart of the
#     server, and resume once there is room: their finished tiles are not
#     built again and their DAGs are the uninterrupted build's;
#   - --disk-reserve: uploads that would take the free space under it are
#     507, and a queued job does not start into it while another build runs;
#   - a server killed while a build runs starts again on a full disk;
#   - a server killed while an upload arrives removes it when it starts again;
#   - a preview (and `svodag render`) whose picture meets the full disk is
#     507 (exit 5 and the disk-full line), nothing cached, and the picture
#     once there is room (it was a 200 of no bytes, cached and served so).
# Every client and build is held at a known point: a raw client sends half
# its body and waits for the test, a build stops at SVODAG_CRASH_AT.
#   tests/serve_disk_full_test.sh SVODAG SVODAG_SERVE MESH
set -euo pipefail
svodag=$1
serve=$2
mesh=$3
source "$(dirname "$0")/test_lib.sh"
root=$work/root
mkdir -p "$root"
if ! mount -t tmpfs -o size=64m tmpfs "$root" 2>/dev/null; then
  echo "$test_name: SKIP: cannot mount a tmpfs here (needs root)"
  exit 77
fi
at_exit 'umount -l "$root" 2>/dev/null'
size=$(stat -c %s "$mesh")
half=$((size / 2))
# The reference: svodag build of the same file under an upload's name (upload.FORMAT).
mkdir -p "$work/ref"
cp "$mesh" "$work/ref/upload.ply"
"$svodag" build "$work/ref/upload.ply" --depth 6 --progress none -o "$work/reference.svdag" 2>/dev/null

# No reserve unless a scenario sets $reserve: the others meet the disk itself.
reserve=0
serve_here() { start_server --root "$root" --max-upload 4M --build-threads 1 --disk-reserve "$reserve" "$@"; }
job_of() { sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$1"; }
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
# fill: the root's file system full to its last byte (a file of zeros),
# grown, never truncated first: a job waiting for disk must not see room
# for a moment and resume.
fill() { cat /dev/zero >>"$root/filler" 2>/dev/null || true; }
unfill() { rm -f "$root/filler"; }
# fill_leaving BYTES: all but BYTES of the free space taken.
fill_leaving() {
  fill
  truncate -s "-$1" "$root/filler"
}
# held_children N: the pids of the server's builds once N of them are
# stopped at their crash point.
held_children() {
  wait_until "the server never held $1 builds" builds_held "$1"
  echo $children
}
builds_held() { # N: the server's children in $children, N of them stopped
  local c stopped=0
  children=$(cat /proc/"$pid"/task/*/children 2>/dev/null | tr -s ' ' '\n' | grep . || true)
  for c in $children; do [ "$(process_state "$c")" = T ] && stopped=$((stopped + 1)); done
  [ "$stopped" -ge "$1" ]
}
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
  wait_until "the server never stored the first half of an upload" half_stored "$length"
  held+=("$fd")
}
half_stored() { # LENGTH: one more upload file than $held holds LENGTH / 2 bytes
  [ "$(find "$root/.uploads" -maxdepth 1 -type f -size "$(($1 / 2))c" | wc -l)" -gt "${#held[@]}" ]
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

# --- a build that runs out of disk among its tiles waits for disk and resumes ------------
# Held between its second tile's file and that tile's journal line
# (tile-built:2:stop), the disk filled, let go: the journal or the next tile
# finds the disk full (exit 5). The job's record may wait for room itself;
# given a little (under the 1 MiB a waiting job needs to be tried again) it
# is "waiting_for_disk" with the build's reason, its work directory and
# upload kept, no partial DAG. A server killed and started again keeps them
# and the job waiting; once there is room the job resumes: the tiles
# journaled before the disk filled are not built again (same inode and
# ctime at the resumed build's output write, write-section:1:stop) and the
# DAG is the uninterrupted build's.
SVODAG_CRASH_AT=tile-built:2:stop serve_here
held_build
short=$held_job
fill
kill -CONT "$build_pid"
wait_ended "$build_pid"
# Room for the record, not for a retry of the build.
fill_leaving $((256 * 1024))
wait_for "$short" waiting_for_disk
grep -q 'No space left on device\|bytes left on the file system' "$work/body" || fail "its reason: $(cat "$work/body")"
grep -q 'the job waits for disk' "$work/body" || fail "it does not say it waits: $(cat "$work/body")"
ls "$root" | grep -q "$short" && fail "a partial output is left: $(ls "$root")"
[ -d "$root/.work/$short" ] || fail "the work directory of a job waiting for disk is gone"
finished=$(sed -n 's/^tile \([0-9a-f]*\) .*/\1/p' "$root/.work/$short/journal")
[ -n "$finished" ] || fail "no tile was journaled before the disk filled: $(cat "$root/.work/$short/journal")"
identities() { for t in $finished; do stat -c '%n %i %z' "$root/.work/$short/tiles/$t.svdag"; done; }
before=$(identities)
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
pid=
SVODAG_CRASH_AT=write-section:1:stop serve_here
[ "$(code GET "/v1/builds/$short")" = 200 ] && grep -q '"state":"waiting_for_disk"' "$work/body" ||
  fail "after a restart, the job waiting for disk: $(cat "$work/body")"
[ -d "$root/.work/$short" ] && [ "$(ls "$root/.uploads" | wc -l)" = 1 ] ||
  fail "a restart removed the work or the upload of a job waiting for disk"
unfill
wait_for "$short" running
resumed=$(server_child)
wait_stopped "$resumed"
[ "$(identities)" = "$before" ] || fail "the tiles finished before the disk filled were built again:
$before
now:
$(identities)"
kill -CONT "$resumed"
wait_for "$short" done
[ "$(code GET "/v1/dags/$short")" = 200 ] && cmp -s "$work/body" "$work/reference.svdag" ||
  fail "the build resumed after a full disk is not the uninterrupted build's"
uploads_empty "the resumed build"
[ -z "$(ls -A "$root/.work")" ] || fail "its work directory is left: $(ls -A "$root/.work")"
stop_server

# --- two builds whose output writes find the disk full at once -------------------------
# Both held at their output write (write-section:1:stop), the disk filled,
# both let go: both wait for disk; room given, both resume (held again at
# the same point, let go) and both DAGs are the uninterrupted build's.
SVODAG_CRASH_AT=write-section:1:stop serve_here --max-builds 2
for n in 1 2; do
  [ "$(code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$mesh")" = 202 ] ||
    fail "build $n of two: $(cat "$work/body")"
  two[$n]=$(job_of "$work/body")
done
for n in 1 2; do wait_for "${two[$n]}" running; done
# One at a time, the disk filled again between: the space the first frees
# as it fails must not let the second finish.
for b in $(held_children 2); do
  fill
  kill -CONT "$b"
  wait_ended "$b"
done
fill_leaving $((256 * 1024))
for n in 1 2; do wait_for "${two[$n]}" waiting_for_disk; done
[ "$(ls "$root/.work" | wc -l)" = 2 ] || fail "the two waiting jobs' work: $(ls -A "$root/.work")"
unfill
for n in 1 2; do wait_for "${two[$n]}" running; done
kill -CONT $(held_children 2)
for n in 1 2; do
  wait_for "${two[$n]}" done
  [ "$(code GET "/v1/dags/${two[$n]}")" = 200 ] && cmp -s "$work/body" "$work/reference.svdag" ||
    fail "build $n of two resumed after a full disk is not the uninterrupted build's"
done
uploads_empty "the two resumed builds"
stop_server

# --- the disk's reserve for running builds (--disk-reserve) ----------------------------
# With builds running (held at tile-built:1:stop), the server keeps the
# reserve free for it: an upload whose declared length, or whose chunked
# bytes as they arrive, would take the free space under it is 507 naming
# the reserve, and leaves nothing; a job accepted before the free space
# fell under it waits to start while another build runs (the server says
# so), and starts once there is room again.
reserve=$((16 * 1024 * 1024))
SVODAG_CRASH_AT=tile-built:1:stop serve_here --max-builds 2
held_build
first_held=$held_job
first_pid=$build_pid
fill_leaving $((reserve + size / 2))
[ "$(code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$mesh")" = 507 ] ||
  fail "an upload past the reserve: $(cat "$work/body")"
grep -q "cannot store the upload: [0-9]* bytes are free .* keeps $reserve for the running builds (--disk-reserve)" "$work/body" ||
  fail "its reason: $(cat "$work/body")"
[ "$(code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" -H "Transfer-Encoding: chunked" --data-binary "@$mesh")" = 507 ] ||
  fail "a chunked upload past the reserve: $(cat "$work/body")"
grep -q "keeps $reserve for the running builds" "$work/body" || fail "its reason: $(cat "$work/body")"
[ "$(ls "$root/.uploads" | wc -l)" = 1 ] || fail "the refused uploads left: $(ls -A "$root/.uploads")"
unfill
# A second build held beside the first, of one triangle (its end frees
# next to nothing), and a third queued behind the two.
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$work/one.obj"
[ "$(code POST "/v1/builds?format=obj&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$work/one.obj")" = 202 ] ||
  fail "the small build to hold: $(cat "$work/body")"
second=$(job_of "$work/body")
second_pid=$(held_children 2 | tr ' ' '\n' | grep -vx "$first_pid")
[ "$(code POST "/v1/builds?format=ply&depth=6" -H "Content-Type: application/octet-stream" --data-binary "@$mesh")" = 202 ] ||
  fail "the build to queue: $(cat "$work/body")"
third=$(job_of "$work/body")
fill_leaving $((reserve / 2))
kill -CONT "$second_pid"
wait_for "$second" done
wait_line "$work/serve.err" "job $third waits to start: .*--disk-reserve of $reserve" \
  "the queued job did not wait for the reserve"
[ "$(code GET "/v1/builds/$third")" = 200 ] && grep -q '"state":"queued"' "$work/body" ||
  fail "a job started into the running build's reserve: $(cat "$work/body")"
unfill
wait_for "$third" running
kill -CONT $(held_children 2)
for job in "$first_held" "$third"; do
  wait_for "$job" done
  [ "$(code GET "/v1/dags/$job")" = 200 ] && cmp -s "$work/body" "$work/reference.svdag" ||
    fail "a build beside the reserve is not the uninterrupted build's"
done
uploads_empty "the builds beside the reserve"
stop_server
reserve=0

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
wait_line "$work/serve.err" "its end is not recorded yet" "the server did not say why"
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

# --- a server killed while a build runs, started again on a full disk -----------------
# The new server cannot record the build queued again (SQLITE_FULL): it
# serves all the same (it exited, "database or disk is full"), the build
# runs from its queue, meets the full disk and waits for it, and once there
# is room it is done with the uninterrupted build's bytes.
SVODAG_CRASH_AT=tile-built:1:stop serve_here
held_build
again=$held_job
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
pid=
wait_ended "$build_pid"  # it dies with its server
fill
serve_here
[ "$(code GET "/v1/builds/$again")" = 200 ] || fail "a server started again on a full disk: $(cat "$work/body")"
unfill
wait_for "$again" done
[ "$(code GET "/v1/dags/$again")" = 200 ] && cmp -s "$work/body" "$work/reference.svdag" ||
  fail "the build resumed by a server started on a full disk is not the uninterrupted build's"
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

# --- a preview whose picture meets the full disk ----------------------------------------
fill
preview="/v1/dags/$again/preview.png?width=32&height=32"
[ "$(code GET "$preview")" = 507 ] || fail "a preview on a full disk: $(cat "$work/body")"
grep -q 'previews/.rendering-[0-9]*.png: write failed at byte 0: No space left on device' "$work/body" ||
  fail "its message: $(cat "$work/body")"
[ -z "$(ls -A "$root/.svodag-serve/previews")" ] ||
  fail "cached on a full disk: $(ls -la "$root/.svodag-serve/previews")"
rc=0
"$svodag" render "$root/$again.svdag" -o "$root/r.png" --width 32 --height 32 2>"$work/render.err" || rc=$?
[ "$rc" = 5 ] && [ "$(tail -n 1 "$work/render.err")" = "svodag: failure-kind: disk-full" ] ||
  fail "svodag render on a full disk exited $rc: $(cat "$work/render.err")"
[ ! -e "$root/r.png" ] || fail "svodag render left r.png on a full disk"
unfill
[ "$(code GET "$preview")" = 200 ] || fail "the preview once there is room: $(cat "$work/body")"
[ "$(head -c 8 "$work/body" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] ||
  fail "the preview is no PNG: $(stat -c %s "$work/body") bytes"
stop_server
echo "$test_name: ok"
