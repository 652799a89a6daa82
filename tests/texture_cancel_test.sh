#!/usr/bin/env bash
# A build stopped while its texture reader works stops that reader too
# (pipeline/texture.cpp, ReaderProcess): SIGTERM (svodag-serve's DELETE) and
# Ctrl-C stop the build at once with "cancelled", its work kept, where the
# build waited on a reader caught in a loop until its CPU limit (minutes);
# and a build killed with SIGKILL (a time limit, the server stopped) takes
# the reader with it, which ran on orphaned to its own limits. The reader is
# held at its crash point (SVODAG_CRASH_AT=texture-reader-image:1:stop) as a
# decoder caught in a corrupt image would be, or after its answer's header
# (texture-reader-answer); the held reader's descriptors are listed. Through
# svodag-serve: a DELETE of such a job ends its build, and the job's worker
# takes the next.
#   tests/texture_cancel_test.sh SVODAG SVODAG_SERVE
set -euo pipefail
svodag=$1
serve=$2
source "$(dirname "$0")/test_lib.sh"
hide_kill_notices
oiiotool --pattern checker:width=2:height=2 8x8 3 -d uint8 -o "$work/c.png"
printf 'newmtl a\nmap_Kd c.png\n' >"$work/m.mtl"
printf 'mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 1\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nusemtl a\nf 1/1 2/2 3/3\nf 2/2 4/4 3/3\n' >"$work/m.obj"
build() { "$svodag" build "$work/m.obj" --depth 6 --threads 2 --progress none "$@"; }
build -o "$work/whole.svdag" --work "$work/whole" || fail "the build never interrupted failed"

# reader_of BUILD: the build's texture reader in $reader, once it has one.
has_reader() {
  reader=$(pgrep -P "$1" -f svodag-texture-reader || true)
  [ -n "$reader" ] && return 0
  kill -0 "$1" 2>/dev/null || fail "the build ended before it started its reader: $(cat "$work/build.err" 2>/dev/null)"
  return 1
}
held_reader() { # BUILD: its reader, stopped at the crash point
  wait_until "the build never started its texture reader" has_reader "$1"
  wait_stopped "$reader" "the texture reader" "$work/build.err"
}

# SIGTERM to the build alone (svodag-serve's DELETE); SIGINT to its whole
# process group, the reader in it (Ctrl-C at a terminal). The reader held
# before it decodes, and (texture-reader-answer) after the first bytes of its
# answer, the texels not sent (a reader stopped or caught mid-answer), where
# the read of the texels waited on the socket for ever. The build runs in
# a group of its own (setsid), with SIGINT not ignored (a script's
# background job ignores it).
for case in TERM:image INT:image TERM:answer; do
  signal=${case%:*} point=texture-reader-${case#*:} name=${case/:/-}
  SVODAG_CRASH_AT=$point:1:stop setsid env --default-signal=INT \
    "$svodag" build "$work/m.obj" --depth 6 --threads 2 --progress none \
    -o "$work/$name.svdag" --work "$work/w$name" 2>"$work/build.err" &
  b=$!
  pids+=("$b")
  held_reader "$b"
  if [ "$signal" = TERM ]; then kill -TERM "$b"; else kill -INT -- -"$b"; fi
  wait_ended "$b" "the build never stopped on SIG$signal while its reader was held at $point"
  code=0
  wait "$b" || code=$?
  [ "$code" = 8 ] || fail "SIG$signal at $point while the reader was held: exit $code, expected 8 (cancelled): $(cat "$work/build.err")"
  grep -q "cancelled by SIG$signal while reading .*m.mtl:2: texture .*c.png" "$work/build.err" ||
    fail "SIG$signal at $point: the error does not say the build was cancelled at the texture: $(cat "$work/build.err")"
  has_ended "$reader" || fail "SIG$signal at $point: the texture reader outlived its build"
  [ ! -e "$work/$name.svdag" ] || fail "SIG$signal at $point: a DAG was written"
  # The work kept resumes to the bytes of a build never interrupted.
  build -o "$work/$name.svdag" --work "$work/w$name" 2>"$work/build.err" ||
    fail "SIG$signal at $point: the run after the cancel failed: $(cat "$work/build.err")"
  cmp -s "$work/whole.svdag" "$work/$name.svdag" || fail "SIG$signal at $point: the resumed build differs"
done

# The reader holds its socket (0), the build's stderr (2: a crashing
# decoder's last words) and the image it was handed, nothing else: not the
# build's stdout (a pipe its caller reads to the end) nor a descriptor the
# build inherited (here 9, as a shell's redirection or a lock would be).
SVODAG_CRASH_AT=texture-reader-image:1:stop "$svodag" build "$work/m.obj" --depth 6 \
  --progress none -o "$work/f.svdag" --work "$work/wf" 2>"$work/build.err" \
  >"$work/build.out" 9>"$work/inherited" &
b=$!
pids+=("$b")
held_reader "$b"
held=$(cd "/proc/$reader/fd" && for fd in *; do printf '%s=%s\n' "$fd" "$(readlink "$fd")"; done)
expected="0=socket:
1=/dev/null
2=$work/build.err
3=$work/c.png"
[ "$(printf '%s\n' "$held" | sed 's/^0=socket:.*/0=socket:/' | sort)" = "$expected" ] ||
  fail "the held reader's descriptors: $held"
kill -9 "$b"
wait "$b" || true
wait_ended "$reader" "the texture reader outlived its build killed with SIGKILL"

# SIGKILL: the build cannot stop its reader; the kernel does (PR_SET_PDEATHSIG).
SVODAG_CRASH_AT=texture-reader-image:1:stop "$svodag" build "$work/m.obj" --depth 6 \
  --progress none -o "$work/k.svdag" --work "$work/wk" 2>"$work/build.err" &
b=$!
pids+=("$b")
held_reader "$b"
kill -9 "$b"
wait "$b" || true
wait_ended "$reader" "the texture reader outlived its build killed with SIGKILL"

# svodag-serve, one build at a time: each job's reader is held.
root=$work/root inputs=$work/inputs
mkdir -p "$root" "$inputs"
cp "$work/m.obj" "$work/m.mtl" "$work/c.png" "$inputs/"
echo "s3cret-token" >"$work/token"
auth=(-H "Authorization: Bearer s3cret-token")
SVODAG_CRASH_AT=texture-reader-image:1:stop start_server --root "$root" --inputs "$inputs" \
  --token-file "$work/token" --max-builds 1 --build-threads 1
submit() { # the new job's id
  expect 202 POST /v1/builds "${auth[@]}" -H "Content-Type: application/json" -d '{"input": "m.obj", "depth": 6}'
  sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' "$work/body"
}
job_build() { # ID: its build's pid in $build
  build=$(pgrep -f -- "--work $root/.work/$1 " || true)
  [ -n "$build" ] && return 0
  seen=$(curl -s "$base/v1/builds/$1" || true)
  return 1
}
first=$(submit)
second=$(submit)
for job in "$first" "$second"; do
  wait_for "$job" running
  wait_until "job $job has no build" job_build "$job"
  held_reader "$build"
  expect 200 DELETE "/v1/builds/$job" "${auth[@]}"
  wait_for "$job" cancelled
  wait_ended "$build" "the build of job $job never stopped after its DELETE"
  has_ended "$reader" || fail "the texture reader of job $job outlived its build"
done
stop_server
echo "$test_name: ok"
