#!/usr/bin/env bash
# Attack kill (docs/robustness.md, "Attack kill"): signal schedules against a
# build whose texture reader is held at a crash point, through the CLI, the
# plan/tile/merge commands and svodag-serve. Each case asserts its outcome;
# processes are held at known points (SVODAG_CRASH_AT, SIGSTOP), never raced.
#   bench/attack/kill/attack_kill.sh SVODAG SVODAG_SERVE
set -euo pipefail
svodag=$1
serve=$2
source "$(dirname "$0")/../../../tests/test_lib.sh"
hide_kill_notices
wait_seconds=60 # each wait: a held process answers in well under a second
cd "$work"
oiiotool --pattern checker:width=2:height=2 8x8 3 -d uint8 -o c.png
oiiotool --pattern constant:color=0.2,0.8,0.4 8x8 3 -d uint8 -o d.png
# Two materials, each its own map_Kd (m.mtl:2 and m.mtl:4).
printf 'newmtl a\nmap_Kd c.png\nnewmtl b\nmap_Kd d.png\n' >m.mtl
printf 'mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 1\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nusemtl a\nf 1/1 2/2 3/3\nusemtl b\nf 2/2 4/4 3/3\n' >m.obj
grid=(--depth 6 --progress none)
"$svodag" build m.obj "${grid[@]}" -o whole.svdag --work whole 2>build.err || fail "the plain build failed: $(cat build.err)"

has_reader() {
  reader=$(pgrep -P "$1" -f svodag-texture-reader || true)
  [ -n "$reader" ] && return 0
  kill -0 "$1" 2>/dev/null || fail "the build ended before it started its reader: $(cat build.err 2>/dev/null)"
  return 1
}
held_reader() {
  wait_until "the build never started its texture reader" has_reader "$1"
  wait_stopped "$reader" "the texture reader" build.err
}
# start_held CRASH NAME: a build in the background, its reader or itself held at CRASH.
start_held() {
  SVODAG_CRASH_AT=$1 "$svodag" build m.obj "${grid[@]}" -o "$2.svdag" --work "w$2" 2>build.err &
  b=$!
  pids+=("$b")
}
# ended_with CODE CASE [PATTERN]: the build $b exited CODE (any of "A|B"), said PATTERN.
ended_with() {
  wait_ended "$b" "$2: the build never stopped"
  code=0
  wait "$b" || code=$?
  [[ "$code" =~ ^($1)$ ]] || fail "$2: exit $code, expected $1: $(cat build.err)"
  [ -z "${3:-}" ] || grep -q -- "$3" build.err || fail "$2: its message: $(cat build.err)"
}
# resumes NAME CASE: the run after the stop ends with the bytes of the plain build.
resumes() {
  "$svodag" build m.obj "${grid[@]}" -o "$1.svdag" --work "w$1" 2>build.err ||
    fail "$2: the run after the stop failed: $(cat build.err)"
  cmp -s whole.svdag "$1.svdag" || fail "$2: the resumed build differs"
  echo "held: $2"
}

# 1. SIGTERM between two textures: the first read, the reader held at the second.
start_held texture-reader-image:2:stop two
held_reader "$b"
kill -TERM "$b"
ended_with 8 "between two textures" "cancelled by SIGTERM while reading .*m.mtl:4: texture .*d.png"
has_ended "$reader" || fail "between two textures: the reader outlived its build"
resumes two "SIGTERM between two textures"

# 2. SIGTERM before the reader starts: the build held after its partition.
start_held partition-done:1:stop early
wait_stopped "$b" "the build" build.err
kill -TERM "$b"
kill -CONT "$b"
ended_with 8 "SIGTERM before the reader" "cancelled by SIGTERM"
resumes early "SIGTERM before the reader starts"

# 3. SIGSTOP of the build, SIGTERM, SIGCONT, the reader held.
start_held texture-reader-image:1:stop stc
held_reader "$b"
kill -STOP "$b"
wait_stopped "$b" "the build" build.err
kill -TERM "$b"
kill -CONT "$b"
ended_with 8 "SIGSTOP SIGTERM SIGCONT" "cancelled by SIGTERM while reading .*m.mtl:2: texture .*c.png"
has_ended "$reader" || fail "SIGSTOP SIGTERM SIGCONT: the reader outlived its build"
resumes stc "SIGSTOP, SIGTERM, SIGCONT of the build"

# 4. Two SIGTERMs at once: the build exits 8, or the second ends it as
# SIGTERM would (143); either way the reader goes and the work resumes.
start_held texture-reader-image:1:stop twice
held_reader "$b"
kill -TERM "$b"
kill -TERM "$b" 2>/dev/null || true
ended_with "8|143" "two SIGTERMs"
wait_ended "$reader" "two SIGTERMs: the reader outlived its build"
resumes twice "two SIGTERMs"

# 5. The reader spinning (a decoder's loop, on the CPU) when SIGTERM comes.
SVODAG_TEXTURE_CPU_SECONDS=600 start_held texture-reader-image:1:spin spin
wait_until "the build never started its texture reader" has_reader "$b"
spinning() { [ "$(process_state "$reader")" = R ] && [ "$(cut -d' ' -f14 "/proc/$reader/stat" 2>/dev/null || echo 0)" -gt 50 ]; }
wait_until "the reader never spun" spinning
kill -TERM "$b"
ended_with 8 "spinning reader" "cancelled by SIGTERM while reading .*m.mtl:2: texture .*c.png"
has_ended "$reader" || fail "spinning reader: it outlived its build"
resumes spin "SIGTERM while the reader spins"

# 6. plan / tile / merge: the tile command reads the textures; SIGTERM to it.
"$svodag" plan m.obj "${grid[@]}" --work wp >/dev/null 2>&1 || fail "plan failed"
SVODAG_CRASH_AT=texture-reader-image:1:stop "$svodag" tile --work wp --shard 0/1 2>build.err &
b=$!
pids+=("$b")
held_reader "$b"
kill -TERM "$b"
ended_with 8 "svodag tile" "cancelled by SIGTERM while reading .*m.mtl:2: texture .*c.png"
has_ended "$reader" || fail "svodag tile: the reader outlived it"
"$svodag" tile --work wp --shard 0/1 2>build.err || fail "the tile after the stop: $(cat build.err)"
"$svodag" merge --work wp -o p.svdag 2>build.err || fail "merge: $(cat build.err)"
cmp -s whole.svdag p.svdag || fail "svodag tile: the merged DAG differs"
echo "held: SIGTERM to svodag tile with its reader held"

# 7. svodag-serve killed with SIGKILL while a job's reader is held: neither
# the build nor the reader is left; a server started again resumes the job
# to the bytes of a job never stopped.
root=$work/root inputs=$work/inputs
mkdir -p "$root" "$inputs"
cp m.obj m.mtl c.png d.png "$inputs/"
submit() {
  expect 202 POST /v1/builds -H "Content-Type: application/json" -d '{"input": "m.obj", "depth": 6}'
  sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body"
}
job_ended() {
  expect 200 GET "/v1/builds/$1"
  grep -q '"state":"\(failed\|done\|cancelled\)"' "$work/body"
}
job_build() {
  build=$(pgrep -f -- "--work $root/.work/$1 " || true)
  [ -n "$build" ] && return 0
  seen=$(curl -s "$base/v1/builds/$1" || true)
  return 1
}
SVODAG_CRASH_AT=texture-reader-image:1:stop start_server --root "$root" --inputs "$inputs" --max-builds 1 --build-threads 1
job=$(submit)
wait_until "job $job has no build" job_build "$job"
held_reader "$build"
kill -9 "$pid"
wait "$pid" 2>/dev/null || true
pid=
wait_ended "$build" "the build outlived its server killed with SIGKILL"
wait_ended "$reader" "the reader outlived its server killed with SIGKILL"
start_server --root "$root" --inputs "$inputs" --max-builds 1 --build-threads 1
wait_for "$job" done
expect 200 GET "/v1/dags/$job"
cp "$work/body" resumed.svdag
fresh=$(submit)
wait_for "$fresh" done
expect 200 GET "/v1/dags/$fresh"
cmp -s "$work/body" resumed.svdag || fail "the job resumed after SIGKILL of its server differs from a fresh one"
stop_server
echo "held: SIGKILL of svodag-serve with a reader held; resumed to the same bytes"

# 8. --build-time-limit expiring with the reader held: the job fails, its
# build and reader are gone, its worker takes the next job.
SVODAG_CRASH_AT=texture-reader-image:1:stop start_server --root "$root" --inputs "$inputs" \
  --max-builds 1 --build-threads 1 --build-time-limit 1
first=$(submit)
wait_until "job $first has no build" job_build "$first"
firstBuild=$build
wait_for "$first" failed
wait_ended "$firstBuild" "the build outlived its time limit"
# Its reader, held or not yet started when the limit came: none is left
# (this script's readers are the only ones of this path).
no_reader() { ! pgrep -f "^$(dirname "$svodag")/svodag-texture-reader " >/dev/null; }
wait_until "a reader outlived its build's time limit" no_reader
msg=$(sed -n 's/.*"error":"\([^"]*\)".*/\1/p' "$work/body" | head -c 100)
# The worker is free: the next job is built (and stopped by the limit too).
second=$(submit)
wait_for "$second" failed
wait_until "a reader outlived its build's time limit" no_reader
stop_server
echo "held: --build-time-limit with a reader held ($msg)"

# 9. Jobs whose readers are held, submitted and cancelled in a loop: the
# server's descriptors, its processes, the work directories and uploads.
SVODAG_CRASH_AT=texture-reader-image:1:stop start_server --root "$root" --inputs "$inputs" \
  --max-builds 1 --build-threads 1
fds_before=$(ls "/proc/$pid/fd" | wc -l)
for i in $(seq 1 8); do
  job=$(submit)
  wait_until "job $job has no build" job_build "$job"
  held_reader "$build"
  expect 200 DELETE "/v1/builds/$job"
  wait_for "$job" cancelled
  wait_ended "$build" "job $job: its build outlived its DELETE"
  has_ended "$reader" || fail "job $job: its reader outlived its DELETE"
done
no_children() { [ -z "$(cat /proc/"$pid"/task/*/children 2>/dev/null | tr -d ' ')" ]; }
wait_until "the server kept a child" no_children
fds_after=$(ls "/proc/$pid/fd" | wc -l)
[ "$fds_after" -le "$fds_before" ] || fail "the server's descriptors grew from $fds_before to $fds_after"
zombies=$(ps -eo stat=,ppid= | awk -v p="$pid" '$1 ~ /^Z/ && $2 == p' | wc -l)
[ "$zombies" = 0 ] || fail "$zombies zombies of the server"
echo "held: 8 jobs cancelled with their readers held: server fds $fds_before -> $fds_after, no child, no zombie, work dirs: $(ls "$root/.work" 2>/dev/null | wc -l), uploads: $(ls -A "$root/.uploads" 2>/dev/null | wc -l)"
stop_server

# 10. svodag-serve started by a parent that ignores SIGCHLD (inherited
# across exec): a build killed by a signal is a failed job, where the
# kernel reaped it, waitpid found no status and the job was "done".
real_serve=$serve
serve=$work/serve-ignoring-sigchld
printf '#!/bin/sh\nexec python3 -c %s "$@"\n' \
  "'import os, signal, sys; signal.signal(signal.SIGCHLD, signal.SIG_IGN); os.execv(sys.argv[1], sys.argv[1:])' $real_serve" >"$serve"
chmod +x "$serve"
SVODAG_CRASH_AT=tile-built:1:kill start_server --root "$root" --inputs "$inputs" --max-builds 1 --build-threads 1
job=$(submit)
wait_until "job $job never ended" job_ended "$job"
grep -q '"state":"failed"' "$work/body" || fail "a build killed by SIGKILL under an ignored SIGCHLD: $(cat "$work/body")"
stop_server
serve=$real_serve
echo "fixed: svodag-serve under an ignored SIGCHLD: a killed build is a failed job"
echo "$test_name: ok"
