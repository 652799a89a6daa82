# Sourced by every shell test under tests/, after `set -euo pipefail`:
#   source "$(dirname "$0")/test_lib.sh"
# It owns what they all need: the test's name, its scratch directory and
# the cleanup at exit, fail, waits on a condition (each bounded, never a
# sleep that hopes), svodag-serve started on a free port and stopped, and
# requests with their status checked. The binaries are the test's arguments
# (tests/CMakeLists.txt passes them); a server test sets `serve` to
# svodag-serve before it starts one.

# test_name: the test in its messages (its file name without .sh); not
# `name`, which the tests' functions take for their own cases.
test_name=$(basename "$0" .sh)
# tests_dir, top: this folder and the source tree (sample data, docs, deploy).
tests_dir=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
top=$(dirname "$tests_dir")

# work: the scratch directory, removed at exit. Its path is kept apart for
# the cleanup: a test may name something else `work` (a build's --work).
test_scratch=$(mktemp -d)
work=$test_scratch
# pid (the server, or a process the test holds) and pids (any others) are
# killed at exit, so nothing a failed test started outlives it.
pid=
pids=()
exit_steps=()
# at_exit COMMAND: run at exit once the processes are killed, before the
# scratch directory goes (an unmount); the last one added runs first.
at_exit() { exit_steps=("$1" "${exit_steps[@]}"); }
cleanup() {
  local p step
  for p in $pid "${pids[@]}"; do
    kill -9 "$p" 2>/dev/null || true
    wait "$p" 2>/dev/null || true
  done
  for step in "${exit_steps[@]}"; do eval "$step" || true; done
  rm -rf "$test_scratch"
}
trap cleanup EXIT

# fail MESSAGE: the test fails, saying why; a server's last words (its
# serve*.err in the scratch directory) follow.
fail() {
  echo "$test_name: FAIL: $*" >&2
  local log
  for log in "$test_scratch"/serve*.err; do
    [ -f "$log" ] && sed "s|^|  $(basename "$log" .err): |" "$log" | tail -20 >&2
  done
  exit 1
}
# hide_kill_notices: bash's "Killed" notice for each child killed on purpose
# (a crash point's SIGKILL) is expected noise on stderr.
hide_kill_notices() { exec 2> >(grep -v ' Killed ' >&2); }
# exit_of COMMAND...: its exit status; its output in $work/out and $work/err.
exit_of() {
  local code=0
  "$@" >"$test_scratch/out" 2>"$test_scratch/err" || code=$?
  echo "$code"
}

# --- waits: on a condition, polled, bounded --------------------------------------------
# The bound only turns a hang (the defect) into a message; a condition
# holds in well under it on a loaded machine.
wait_seconds=300
# wait_until WHAT COMMAND...: until COMMAND succeeds. COMMAND may fail the
# test itself (the process it waits on ended) and may say what it saw last
# in $seen; past the bound the test fails with "WHAT" and that.
wait_until() {
  local what=$1 deadline=$((SECONDS + wait_seconds))
  shift
  seen=
  until "$@"; do
    ((SECONDS < deadline)) || fail "$what (after $wait_seconds s)${seen:+: $seen}"
    sleep 0.05
  done
}
# process_state PID: its state letter (/proc/PID/stat), empty once it is gone.
process_state() { sed 's/.*) //' "/proc/$1/stat" 2>/dev/null | cut -d' ' -f1 || true; }
is_stopped() { # PID WHAT LOG
  case $(process_state "$1") in
    T) return 0 ;;
    "" | Z | X) fail "$2 ended before it stopped at its crash point${3:+: $(cat "$3" 2>/dev/null)}" ;;
  esac
  return 1
}
# wait_stopped PID [WHAT [LOG]]: until the process stops itself at its crash
# point (SIGSTOP: state T); one that ends first fails the test, its LOG shown.
wait_stopped() {
  local what=${2:-process $1}
  wait_until "$what never stopped at its crash point" is_stopped "$1" "$what" "${3:-}"
}
has_ended() { case $(process_state "$1") in "" | Z | X) return 0 ;; esac; return 1; }
# wait_ended PID [WHAT]: until the process has ended (gone, or a zombie).
wait_ended() { wait_until "${2:-process $1 never ended}" has_ended "$1"; }
none_exists() {
  local p
  for p in "$@"; do [ -e "$p" ] && { seen="$p is still there"; return 1; }; done
  return 0
}
# wait_gone PATH...: until none of the paths exists. A job's end is recorded
# before its work directory and upload are removed (service/README.md), so a
# client can see "cancelled" or "failed" a moment before they go.
wait_gone() { wait_until "a path was never removed" none_exists "$@"; }
has_line() { grep -q -- "$2" "$1"; } # FILE PATTERN
# wait_line FILE PATTERN WHAT: until FILE holds a line matching PATTERN
# (grep); WHAT says what never happened.
wait_line() { wait_until "$3" has_line "$1" "$2"; }

# --- svodag-serve ----------------------------------------------------------------------
listening() { # OUT: the port in OUT once the server ($pid) says it listens
  local alive=1
  kill -0 "$pid" 2>/dev/null || alive=0
  port=$(sed -n 's/.*listening on http:\/\/127.0.0.1:\([0-9]*\).*/\1/p' "$1")
  [ -n "$port" ] && return 0
  [ "$alive" = 1 ] || fail "the server exited before it listened"
  return 1
}
# launch_server LOG FLAGS...: svodag-serve on a free loopback port, in a
# process group of its own (setsid, as a service manager or a terminal
# starts it), its output in $work/LOG.out and LOG.err; sets $pid, $port and
# $base once it says it listens. Variables set before the call
# (SVODAG_CRASH_AT=... start_server) reach it and its children.
launch_server() {
  local log=$1
  shift
  # Emptied first: the background shell may not have opened it yet when it
  # is read, and the last server's port must not be taken for this one's.
  : >"$test_scratch/$log.out"
  setsid "$serve" --port 0 "$@" >"$test_scratch/$log.out" 2>"$test_scratch/$log.err" &
  pid=$!
  port=
  wait_until "the server ($log) never listened" listening "$test_scratch/$log.out"
  base="http://127.0.0.1:$port"
}
# start_server FLAGS...: the test's one server at a time (serve.out, serve.err).
start_server() { launch_server serve "$@"; }
stop_server() {
  kill -TERM "$pid"
  wait "$pid" || fail "the server did not stop cleanly"
  pid=
}
code() { # code METHOD PATH [curl args...]: the status; body in $work/body, headers in $work/headers
  local method=$1 path=$2
  shift 2
  rm -f "$work/body" "$work/headers"
  curl -s -X "$method" -o "$work/body" -D "$work/headers" -w '%{http_code}' "$@" "$base$path" || true # 000: no answer
}
header() { grep -i "^$1:" "$work/headers" | head -1 | cut -d' ' -f2- | tr -d '\r'; }
expect() { # expect STATUS METHOD PATH [curl args...]
  local want=$1
  shift
  local got
  got=$(code "$@")
  [ "$got" = "$want" ] || fail "$1 $2: status $got, expected $want: $(head -c 300 "$work/body" | tr -cd "[:print:]")"
}
no_validation_pending() { # the listing (in $work/body) names no DAG being validated
  expect 200 GET /v1/dags
  seen=$(head -c 300 "$work/body")
  grep -q '"validating":\[\]' "$work/body"
}
# wait_validated: until GET /v1/dags names no DAG being validated, its body
# in $work/body. A server validates the DAGs it finds at start, and any new
# or changed one, in the background; the listing never waits for them.
wait_validated() { wait_until "the server never validated the DAGs of its root" no_validation_pending; }
# metric NAME: the value /metrics gives NAME (with its labels); metric_is
# NAME VALUE: whether it is VALUE (for wait_until; $seen says what it was).
metric() { curl -s --max-time 20 "$base/metrics" | sed -n "s/^$1 //p"; }
metric_is() { seen=$(metric "$1"); [ "$seen" = "$2" ]; }
# A validation held at SVODAG_CRASH_AT=catalog-describe:N:hold, the test
# having made the FIFO $work/hold and exported SVODAG_CRASH_HOLD=$work/hold:
# validation_held waits until the server says it is held there,
# release_validation lets it go on.
validation_held() { wait_line "$work/serve.err" "held at crash point catalog-describe" "the validation never reached its crash point"; }
release_validation() { echo go >"$work/hold"; }
has_child() { # [WAITED_PID]: the server's first child in $child
  child=$(cat /proc/"$pid"/task/*/children 2>/dev/null | tr -s ' ' '\n' | grep . | head -1 || true)
  [ -n "$child" ] && return 0
  [ -n "${1:-}" ] && ! kill -0 "$1" 2>/dev/null && fail "the request ended and the server started no child"
  return 1
}
# server_child [WAITED_PID]: the pid of the server's first child (a preview's
# renderer, a build), once it has one; fails if WAITED_PID (the request that
# should start it) ends first.
server_child() {
  wait_until "the server started no child" has_child "${1:-}"
  echo "$child"
}
job_in() { # ID STATE
  expect 200 GET "/v1/builds/$1"
  seen=$(cat "$work/body")
  grep -q "\"state\":\"$2\"" "$work/body" && return 0
  grep -q '"state":"\(failed\|done\|cancelled\)"' "$work/body" && fail "build $1: $seen, expected $2"
  return 1
}
# wait_for ID STATE: until build ID is in STATE (its status in $work/body);
# one that ends in another state fails the test.
wait_for() { wait_until "build $1 never reached $2" job_in "$1" "$2"; }
build_held() { # ID ROOT
  held=$(pgrep -f -- "--work $2/.work/$1 " || true)
  [ -n "$held" ] && [[ "$(ps -o stat= -p "$held" 2>/dev/null)" == T* ]] && return 0
  seen=$(curl -s "$base/v1/builds/$1" || true)
  return 1
}
# wait_held ID [ROOT]: until the build of job ID (its work directory under
# ROOT, $root by default) stops at its crash point; its pid in $held.
wait_held() {
  held=
  wait_until "the build of $1 never stopped at its crash point" build_held "$1" "${2:-$root}"
}
is_empty() { [ -z "$(ls -A "$1")" ] || { seen="left in $1: $(ls -A "$1")"; return 1; }; }
# uploads_empty WHAT: until $root/.uploads holds nothing. An upload is
# removed when its request or its job ends, which may be just after the answer.
uploads_empty() { wait_until "$1" is_empty "$root/.uploads"; }
