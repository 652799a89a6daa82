#!/usr/bin/env bash
# A cancel (SIGTERM, as svodag-serve's DELETE sends; SIGINT, as Ctrl-C) stops
# a build at its next check (core/interrupter.h) with exit 8, names the
# signal, writes no output, and leaves a work directory that a rerun of the
# same command resumes to the bytes of an uninterrupted build. Each build is
# held (SIGSTOP) at a known crash point while the signal is sent, so the
# signal arrives at a known place, whatever the machine's speed.
#   tests/cancel_test.sh SVODAG_BINARY MESH
set -euo pipefail
set -m  # background jobs keep SIGINT (without job control bash ignores it for them)
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"

build=("$svodag" build "$mesh" --depth 9 --tile-depth 6 --threads 2 --progress none)
"${build[@]}" -o "$work/reference.svdag" 2>/dev/null

# cancel NAME CRASH SIGNAL COMMAND...: COMMAND held at CRASH, sent SIGNAL
# then SIGCONT; it must exit 8 naming the signal, with no output written.
cancel() {
  local name=$1 crash=$2 signal=$3
  shift 3
  (exec env SVODAG_CRASH_AT="$crash" "$@" 2>"$work/$name.err") &  # exec: $! is the command itself
  local pid=$!
  wait_stopped "$pid" "$name (SVODAG_CRASH_AT=$crash)" "$work/$name.err"
  kill "-$signal" "$pid"
  kill -CONT "$pid"
  set +e
  wait "$pid"; code=$?
  # With job control, wait may report the stop it saw before SIGCONT.
  while [ "$code" -eq 147 ]; do wait "$pid"; code=$?; done  # 128 + SIGSTOP
  set -e
  [ "$code" -eq 8 ] || fail "$name: $signal at $crash: exit $code, want 8: $(cat "$work/$name.err")"
  grep -q "cancelled by SIG$signal" "$work/$name.err" || fail "$name: the message does not name $signal: $(cat "$work/$name.err")"
  grep -q "run the same command again" "$work/$name.err" || fail "$name: the message does not say how to continue: $(cat "$work/$name.err")"
}

# resumed NAME OUTPUT COMMAND...: COMMAND, run again, resumes to the reference bytes.
resumed() {
  local name=$1 output=$2
  shift 2
  "$@" 2>"$work/$name.rerun.err" || fail "$name: the rerun failed: $(cat "$work/$name.rerun.err")"
  cmp -s "$output" "$work/reference.svdag" || fail "$name: the resumed build differs from an uninterrupted one"
}

# SIGTERM while the tiles are built: the finished tiles are kept and reused.
cancel term tile-built:3:stop TERM "${build[@]}" -o "$work/term.svdag" --work "$work/term.work" --keep-work
[ ! -e "$work/term.svdag" ] || fail "term: a cancelled build wrote its output"
tiles=$(ls "$work/term.work/tiles" | wc -l)
[ "$tiles" -ge 3 ] || fail "term: the cancelled build kept $tiles tiles, want at least 3"
resumed term "$work/term.svdag" "${build[@]}" -o "$work/term.svdag" --work "$work/term.work"

# SIGINT (Ctrl-C) during the partition, in the default work directory.
cancel int partition-batch:1:stop INT "${build[@]}" -o "$work/int.svdag"
[ ! -e "$work/int.svdag" ] || fail "int: a cancelled build wrote its output"
[ -d "$work/int.svdag.work" ] || fail "int: the cancelled build left no work directory to resume"
resumed int "$work/int.svdag" "${build[@]}" -o "$work/int.svdag"

# SIGTERM in the middle of the merge (after its second level).
cancel merge merge-level:2:stop TERM "${build[@]}" -o "$work/merge.svdag"
[ ! -e "$work/merge.svdag" ] || fail "merge: a cancelled build wrote its output"
resumed merge "$work/merge.svdag" "${build[@]}" -o "$work/merge.svdag"

# The cluster's steps: svodag tile and svodag merge stop the same way.
"$svodag" plan "$mesh" --depth 9 --tile-depth 6 --work "$work/plan" --progress none >/dev/null
cancel shard tile-built:2:stop TERM "$svodag" tile --work "$work/plan" --shard 0/1 --threads 2 --progress none
"$svodag" tile --work "$work/plan" --shard 0/1 --threads 2 --progress none 2>/dev/null
cancel merge-step merge-level:1:stop INT "$svodag" merge --work "$work/plan" -o "$work/planned.svdag" --threads 2 --progress none
[ ! -e "$work/planned.svdag" ] || fail "merge-step: a cancelled merge wrote its output"
resumed merge-step "$work/planned.svdag" "$svodag" merge --work "$work/plan" -o "$work/planned.svdag" --threads 2 --progress none
echo "cancel_test: ok"
