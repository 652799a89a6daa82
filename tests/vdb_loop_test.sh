#!/usr/bin/env bash
# A corrupt .vdb that sends the reader into a loop: the reader (a child of
# `svodag import --vdb`) is bounded in CPU time, so the import ends with
# "IN.vdb: corrupt or unreadable OpenVDB file (the reader ran past its CPU
# time limit ...)", exit 3, and no output. The loop is the reader held
# spinning at a crash point (SVODAG_CRASH_AT=NAME:1:spin) while it reads the
# grids and while it expands the voxels, under a floor of 1 s
# (SVODAG_VDB_CPU_SECONDS=1) and --memory 16M (1 s more to read); CPU time
# is spent deterministically.
#   tests/vdb_loop_test.sh SVODAG MESH
set -euo pipefail
svodag=$1
mesh=$2
source "$(dirname "$0")/test_lib.sh"
"$svodag" build "$mesh" -o "$work/in.svdag" --depth 6 --threads 1 --progress none 2>/dev/null
"$svodag" export --vdb "$work/in.svdag" "$work/in.vdb" 2>/dev/null
# The same floor lets the file's own import through.
SVODAG_VDB_CPU_SECONDS=1 "$svodag" import --vdb "$work/in.vdb" -o "$work/plain.svdag" --memory 16M \
  2>"$work/err" || fail "the import under a floor of 1 s failed: $(cat "$work/err")"
for point in vdb-grids-read vdb-voxels; do
  rm -f "$work/out.svdag"
  rc=0
  SVODAG_VDB_CPU_SECONDS=1 SVODAG_CRASH_AT=$point:1:spin \
    "$svodag" import --vdb "$work/in.vdb" -o "$work/out.svdag" --memory 16M 2>"$work/err" || rc=$?
  [ "$rc" = 3 ] || fail "$point: the import exited $rc, expected 3 (input): $(cat "$work/err")"
  grep -q "in.vdb: corrupt or unreadable OpenVDB file (the reader ran past its CPU time limit of 2 s" \
    "$work/err" || fail "$point: its message: $(cat "$work/err")"
  [ ! -e "$work/out.svdag" ] || fail "$point: an output was written"
done

# The same loop under a caller that blocks SIGXCPU and SIGALRM (a program
# that takes its signals by signalfd; the mask is inherited across fork and
# exec) and ignores SIGCHLD (inherited across exec): the reader's own limits
# still end it, where it spun for ever, and its end is told, where the
# kernel reaped it and the import said "the reader's output broke off: ".
SVODAG_VDB_CPU_SECONDS=1 SVODAG_CRASH_AT=vdb-grids-read:1:spin python3 -c '
import os, signal, sys
signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGXCPU, signal.SIGALRM})
signal.signal(signal.SIGCHLD, signal.SIG_IGN)
os.execv(sys.argv[1], sys.argv[1:])' "$svodag" import --vdb "$work/in.vdb" -o "$work/masked.svdag" \
  --memory 16M 2>"$work/err" &
import=$!
pids+=("$import")
wait_ended "$import" "the import under a blocked SIGXCPU never ended: its reader spins on"
rc=0
wait "$import" || rc=$?
[ "$rc" = 3 ] || fail "blocked SIGXCPU: the import exited $rc, expected 3: $(cat "$work/err")"
grep -q "the reader ran past its CPU time limit of 2 s" "$work/err" ||
  fail "blocked SIGXCPU: its message: $(cat "$work/err")"

# The reader child holds the pipe of its answer, stderr and /dev/null as
# stdin and stdout, nothing else: not a descriptor the import inherited
# without FD_CLOEXEC (9 here, as a shell's redirection or a caller's lock
# would be), which it kept open past its owner's end.
SVODAG_CRASH_AT=vdb-grids-read:1:stop "$svodag" import --vdb "$work/in.vdb" -o "$work/held.svdag" \
  --memory 16M 2>"$work/err" >"$work/out" 9>"$work/inherited" &
import=$!
pids+=("$import")
has_child_of() { reader=$(pgrep -P "$1" || true); [ -n "$reader" ]; }
wait_until "the import started no reader" has_child_of "$import"
wait_stopped "$reader" "the OpenVDB reader" "$work/err"
held=$(cd "/proc/$reader/fd" && for fd in *; do printf '%s=%s\n' "$fd" "$(readlink "$fd")"; done)
[ "$(printf '%s\n' "$held" | sed 's/^[0-9]*=pipe:.*/pipe/' | sort)" = "0=/dev/null
1=/dev/null
2=$work/err
pipe" ] || fail "the held OpenVDB reader's descriptors: $held"
kill -9 "$import"
wait "$import" || true
wait_ended "$reader" "the OpenVDB reader outlived its import killed with SIGKILL"
echo "vdb_loop_test: ok"
