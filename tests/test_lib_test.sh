#!/usr/bin/env bash
# tests/test_lib.sh itself: each wait fails past its bound or when what it
# waits on ends, with a message naming it; a server that exits before it
# listens fails its start with its own error; a test that fails or passes
# leaves no scratch directory and no process it started.
#   tests/test_lib_test.sh SVODAG_SERVE
set -euo pipefail
serve=$1
source "$(dirname "$0")/test_lib.sh"

# probe CASE: a test that sources the library and runs CASE (bash), with a
# bound of 1 s; its exit status in $code, its stderr in $work/probe.err.
# CASE writes what it leaves to be checked under $outer (this test's $work).
cat >"$work/probe_test.sh" <<EOF
#!/usr/bin/env bash
set -euo pipefail
serve=$serve
outer=$work
source "$tests_dir/test_lib.sh"
echo "\$work" >"\$outer/probe.scratch"
wait_seconds=1
eval "\$1"
EOF
chmod +x "$work/probe_test.sh"
probe() {
  code=0
  "$work/probe_test.sh" "$1" 2>"$work/probe.err" || code=$?
  [ ! -e "$(cat "$work/probe.scratch")" ] || fail "$1: its scratch directory was left"
}
said() { # CODE MESSAGE: the probe exited CODE and its first stderr line is MESSAGE
  [ "$code" = "$1" ] && [ "$(head -1 "$work/probe.err")" = "$2" ] ||
    fail "exit $code, expected $1; stderr: $(cat "$work/probe.err"), expected: $2"
}

probe 'never() { seen="nothing yet"; return 1; }; wait_until "the thing never came" never'
said 1 "probe_test: FAIL: the thing never came (after 1 s): nothing yet"

probe 'true & wait_stopped $! "the short process"'
said 1 "probe_test: FAIL: the short process ended before it stopped at its crash point"

probe 'sleep 100 & p=$!; echo $p >"$outer/probe.pid"; pids+=($p); wait_ended $p "the sleeper never ended"'
said 1 "probe_test: FAIL: the sleeper never ended (after 1 s)"
has_ended "$(cat "$work/probe.pid")" || fail "a process in \$pids outlived its failed test"

probe 'start_server --no-such-flag'
said 1 "probe_test: FAIL: the server exited before it listened"
grep -q "^  serve: " "$work/probe.err" || fail "the server's own error is not shown: $(cat "$work/probe.err")"

# A server that listens: it answers, and is killed when its test ends.
probe 'mkdir "$work/root"; start_server --root "$work/root"; expect 200 GET /healthz; echo $pid >"$outer/probe.pid"'
said 0 ""
wait_ended "$(cat "$work/probe.pid")" "a server outlived its test"
echo "test_lib_test: ok"
