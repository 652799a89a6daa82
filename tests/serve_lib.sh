# Sourced by the svodag-serve tests: a work directory removed at exit, fail,
# a server started in the background and stopped, and curl requests with
# their status checked, and a wait for a process held at a crash point.
# The sourcing script
# sets `name` (its name in messages) and `serve` (the svodag-serve binary).
work=$(mktemp -d)
pid=
cleanup() {
  [ -n "$pid" ] && kill -9 "$pid" 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
fail() {
  echo "$name: FAIL: $*" >&2
  [ -f "$work/serve.err" ] && sed 's/^/  server: /' "$work/serve.err" | tail -20 >&2
  exit 1
}
# start_server FLAGS...: svodag-serve on a free loopback port, in a process
# group of its own (setsid, as a service manager or a terminal starts it);
# sets $pid, $port, $base once it listens. Variables set before the call
# (SVODAG_CRASH_AT=... start_server) reach it and its children.
start_server() {
  # Emptied first: the background shell may not have opened it yet when it
  # is read, and the last server's port must not be taken for this one's.
  : >"$work/serve.out"
  setsid "$serve" --port 0 "$@" >"$work/serve.out" 2>"$work/serve.err" &
  pid=$!
  port=
  # Until it listens or exits; the bound only turns a hang into a message.
  for _ in $(seq 3000); do
    port=$(sed -n 's/.*listening on http:\/\/127.0.0.1:\([0-9]*\).*/\1/p' "$work/serve.out")
    [ -n "$port" ] && break
    kill -0 "$pid" 2>/dev/null || fail "the server exited before it listened"
    sleep 0.1
  done
  [ -n "$port" ] || fail "the server did not start"
  base="http://127.0.0.1:$port"
}
stop_server() {
  kill -TERM "$pid"
  wait "$pid" || fail "the server did not stop cleanly"
  pid=
}
code() { # code METHOD PATH [curl args...]: the status; body in $work/body, headers in $work/headers
  local method=$1 path=$2
  shift 2
  rm -f "$work/body" "$work/headers"
  curl -s -X "$method" -o "$work/body" -D "$work/headers" -w '%{http_code}' "$@" "$base$path" || true  # 000: no answer
}
# wait_stopped PID: until the process stops itself at its crash point
# (SIGSTOP: state T in /proc/PID/stat); a process that ends first fails.
wait_stopped() {
  for _ in $(seq 3000); do
    local state
    state=$(sed 's/.*) //' "/proc/$1/stat" 2>/dev/null | cut -d' ' -f1) || true
    [ -n "$state" ] || fail "process $1 ended before its crash point"
    [ "$state" = T ] && return 0
    sleep 0.1
  done
  fail "process $1 never stopped at its crash point"
}
# server_child [WAITED_PID]: the pid of the server's first child (a preview's
# renderer, a build), once it has one; fails if WAITED_PID (the request that
# should start it) ends first.
server_child() {
  for _ in $(seq 3000); do
    local child
    child=$(cat /proc/"$pid"/task/*/children 2>/dev/null | tr -s ' ' '\n' | grep . | head -1 || true)
    [ -n "$child" ] && { echo "$child"; return 0; }
    [ -n "${1:-}" ] && ! kill -0 "$1" 2>/dev/null && fail "the request ended and the server started no child"
    sleep 0.1
  done
  fail "the server started no child"
}
source "$(dirname "${BASH_SOURCE[0]}")/poll_lib.sh"
header() { grep -i "^$1:" "$work/headers" | head -1 | cut -d' ' -f2- | tr -d '\r'; }
expect() { # expect STATUS METHOD PATH [curl args...]
  local want=$1
  shift
  local got
  got=$(code "$@")
  [ "$got" = "$want" ] || fail "$1 $2: status $got, expected $want: $(head -c 300 "$work/body" | tr -cd "[:print:]")"
}
